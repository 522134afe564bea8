// robot.h: the simulated robot around the MCU: H-bridge motors driving wheels whose
// quadrature encoders toggle the firmware's interrupt pins, plus servos, buzzer and RGB
// LEDs measured from their pins. Pins come from firmware/rovi/board.h.
#pragma once
#include "board.h"
#include "meter.h"

// First-order wheel model: full PWM gives WHEEL_MAX_TPS encoder ticks/s after ~TAU
// (the same constants as the Python emulator, so one suite fits both).
#define WHEEL_MAX_TPS 1500.0
#define WHEEL_TAU_S 0.08

typedef struct {
    meter_t pwm, in1, in2;
    avr_t *avr;
    int pin_a, pin_b;
    int64_t phase;        // quadrature state index: +1 per quarter cycle forward
    int64_t count;        // A edges, signed: the firmware's count if it counts A edges
    double pos;           // wheel position in quarter cycles (continuous, includes pushes)
    double tps;           // wheel speed, ticks/s (one tick = one A edge)
    int todo;             // quarter steps left in this quantum
    uint64_t step_cycles; // spacing of those steps
    int signed_duty;      // -255..255 as seen on the pins
    uint64_t changed_at;  // cycle when signed_duty last changed
} wheel_t;

typedef struct {
    avr_t *avr;
    wheel_t wheel[MOTOR_COUNT];
    meter_t servo[SERVO_COUNT];
    meter_t buzzer;
    meter_t rgb[RGB_COUNT][3];
} robot_t;

void robot_init(robot_t *r, avr_t *avr);
// Advance the motor model by one quantum of dt cycles and schedule encoder edges.
void robot_step(robot_t *r, uint64_t dt);
// After an MCU reset: drive the encoder pins again, forget pin history.
void robot_after_reset(robot_t *r);
void robot_perturb(robot_t *r, int wheel, int ticks);
void robot_state_json(robot_t *r, jbuf_t *b);
