// sim.h: shared pieces of the rovi simavr harness (firmware/sim).
// The harness runs the real firmware ELF on an emulated ATmega2560 and plays the robot
// around it: motors and encoders, sonar, servos, buzzer, RGB, and the serial link.
#pragma once
#include <stdbool.h>
#include <stdint.h>
#include <stddef.h>

#include "sim_avr.h"

#define SIM_FREQ 16000000u
#define CYCLES_PER_MS (SIM_FREQ / 1000u)
#define CYCLES_PER_US (SIM_FREQ / 1000000u)

static inline double cycles_ms(uint64_t cycles) { return cycles / (double)CYCLES_PER_MS; }

// The IRQ of an Arduino Mega digital pin (board.h numbers), via the core's variant table.
avr_irq_t *pin_irq(avr_t *avr, int arduino_pin);
// Drive an input pin from outside (an encoder), so that it stays at that level.
void pin_drive(avr_t *avr, int arduino_pin, int level);

// A growable-enough text buffer for JSON replies.
typedef struct {
    char data[8192];
    size_t len;
} jbuf_t;
void jb_printf(jbuf_t *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
// Duty (0..1) a timer's compare output puts on this pin, or -1 if the pin is not
// under PWM control right now (then its level is what it outputs).
double pin_pwm_duty(avr_t *avr, int arduino_pin);
