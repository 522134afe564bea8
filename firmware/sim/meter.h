// meter.h: watch one output pin and measure what it does, from edge cycle stamps.
// One meter type serves PWM duty (motors, RGB), pulse width (servos) and tone
// frequency and bursts (buzzer), so every actuator is judged from its pin alone.
#pragma once
#include "sim.h"

typedef struct {
    avr_t *avr;
    uint8_t level;
    bool seen;             // at least one edge since attach/reset
    uint64_t last_edge;    // cycle of the latest edge (either way)
    uint64_t rise;         // cycle of the latest rising edge
    uint64_t high;         // width of the latest complete high pulse, cycles
    uint64_t period;       // latest rise-to-rise time, cycles (0 = not yet known)
    uint64_t gap;          // quiet time (cycles) that ends a burst of toggling
    uint32_t bursts;       // bursts started (a beep is one burst)
    uint32_t rises;        // rising edges seen
    uint64_t burst_period; // period measured in the current/latest burst
} meter_t;

void meter_attach(meter_t *m, avr_t *avr, int arduino_pin, uint64_t gap_cycles);
void meter_reset(meter_t *m);
// Toggling now: an edge came within 2.5 periods (PWM) or the burst gap.
bool meter_toggling(const meter_t *m, uint64_t now);
// Fraction of time high, 0..1: the last complete period while toggling, else the level.
double meter_duty(const meter_t *m, uint64_t now);
