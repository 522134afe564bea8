// robot.c: motors -> wheels -> quadrature edges, and actuator measurement (see robot.h).
#include <math.h>
#include <stdlib.h>

#include "robot.h"

// Perturbations are emitted no faster than one quarter cycle per 20 us, so the
// firmware's encoder ISR (a few us) sees every edge.
#define MIN_STEP_CYCLES (20 * CYCLES_PER_US)

static const uint8_t QUAD_A[4] = {0, 1, 1, 0};
static const uint8_t QUAD_B[4] = {0, 0, 1, 1};

static void wheel_drive_pins(wheel_t *w) {
    int s = (int)(((w->phase % 4) + 4) % 4);
    pin_drive(w->avr, w->pin_a, QUAD_A[s]);
    pin_drive(w->avr, w->pin_b, QUAD_B[s]);
}

// Forward = A leads B: A changes to differ from B. An ISR on A that counts +1 when
// A != B after the edge (times ENCODER_POLARITY) counts forward as positive.
static void wheel_quarter(wheel_t *w, int dir) {
    int before = (int)(((w->phase % 4) + 4) % 4);
    w->phase += dir;
    int after = (int)(((w->phase % 4) + 4) % 4);
    if (QUAD_A[before] != QUAD_A[after])
        w->count += dir;
    wheel_drive_pins(w);
}

static avr_cycle_count_t wheel_timer(avr_t *avr, avr_cycle_count_t when, void *param) {
    (void)avr;
    wheel_t *w = param;
    if (w->todo == 0)
        return 0;
    int dir = w->todo > 0 ? 1 : -1;
    wheel_quarter(w, dir);
    w->todo -= dir;
    return w->todo ? when + w->step_cycles : 0;
}

void robot_init(robot_t *r, avr_t *avr) {
    r->avr = avr;
    const uint64_t ms = CYCLES_PER_MS;
    for (int i = 0; i < MOTOR_COUNT; i++) {
        wheel_t *w = &r->wheel[i];
        meter_attach(&w->pwm, avr, MOTOR_PWM_PINS[i], 5 * ms);
        meter_attach(&w->in1, avr, MOTOR_IN1_PINS[i], 5 * ms);
        meter_attach(&w->in2, avr, MOTOR_IN2_PINS[i], 5 * ms);
    }
    for (int i = 0; i < ENCODER_COUNT && i < MOTOR_COUNT; i++) {
        r->wheel[i].avr = avr;
        r->wheel[i].pin_a = ENCODER_A_PINS[i];
        r->wheel[i].pin_b = ENCODER_B_PINS[i];
        wheel_drive_pins(&r->wheel[i]);
    }
    for (int i = 0; i < SERVO_COUNT; i++)
        meter_attach(&r->servo[i], avr, SERVO_PINS[i], 60 * ms);
    // A beep ends after 2 ms without a toggle (tone() toggles every half period).
    meter_attach(&r->buzzer, avr, BUZZER_PIN, 2 * ms);
    for (int i = 0; i < RGB_COUNT; i++)
        for (int c = 0; c < 3; c++)
            meter_attach(&r->rgb[i][c], avr, RGB_PINS[i][c], 5 * ms);
}

// Duty of a PWM output: the timer's compare unit if it drives the pin, else the level.
static double output_duty(avr_t *avr, int pin, const meter_t *m, uint64_t now) {
    double d = pin_pwm_duty(avr, pin);
    return d >= 0 ? d : meter_duty(m, now);
}

static int wheel_signed_duty(robot_t *r, int channel, uint64_t now) {
    wheel_t *w = &r->wheel[channel];
    double duty = output_duty(r->avr, MOTOR_PWM_PINS[channel], &w->pwm, now);
    int in1 = w->in1.level, in2 = w->in2.level;
    int dir = (in1 && !in2) ? 1 : (in2 && !in1) ? -1 : 0;
    return (int)lround(duty * 255.0) * dir * MOTOR_POLARITY[channel];
}

void robot_step(robot_t *r, uint64_t dt) {
    uint64_t now = r->avr->cycle;
    double dt_s = dt / (double)SIM_FREQ;
    double k = 1.0 - exp(-dt_s / WHEEL_TAU_S);
    for (int i = 0; i < MOTOR_COUNT; i++) {
        wheel_t *w = &r->wheel[i];
        int sd = wheel_signed_duty(r, i, now);
        if (sd != w->signed_duty) {
            // Seen at quantum resolution; a direction pin edge inside the quantum is exact.
            uint64_t at = now, latest = 0;
            if (w->in1.last_edge + dt > now && w->in1.last_edge <= now)
                latest = w->in1.last_edge;
            if (w->in2.last_edge + dt > now && w->in2.last_edge <= now && w->in2.last_edge > latest)
                latest = w->in2.last_edge;
            if (latest)
                at = latest;
            w->signed_duty = sd;
            w->changed_at = at;
        }
        if (i >= ENCODER_COUNT)
            continue;
        double target = sd / 255.0 * WHEEL_MAX_TPS;
        w->tps += (target - w->tps) * k;
        w->pos += w->tps * 2.0 * dt_s;
        // Quarter steps owed (model motion plus pushes); what does not fit this quantum
        // at the minimum spacing is carried to the next one.
        int64_t due = (int64_t)floor(w->pos) - w->phase;
        int64_t max_steps = (int64_t)(dt / MIN_STEP_CYCLES);
        if (due > max_steps)
            due = max_steps;
        if (due < -max_steps)
            due = -max_steps;
        avr_cycle_timer_cancel(r->avr, wheel_timer, w);
        w->todo = (int)due;
        if (due) {
            w->step_cycles = dt / (uint64_t)llabs(due);
            avr_cycle_timer_register(r->avr, w->step_cycles / 2 + 1, wheel_timer, w);
        }
    }
}

void robot_after_reset(robot_t *r) {
    for (int i = 0; i < MOTOR_COUNT; i++) {
        wheel_t *w = &r->wheel[i];
        meter_reset(&w->pwm);
        meter_reset(&w->in1);
        meter_reset(&w->in2);
        w->todo = 0;
        if (i < ENCODER_COUNT) {
            // The reset cleared the PIN registers; toggle so the level goes through.
            int s = (int)(((w->phase % 4) + 4) % 4);
            pin_drive(r->avr, w->pin_a, !QUAD_A[s]);
            pin_drive(r->avr, w->pin_b, !QUAD_B[s]);
            wheel_drive_pins(w);
        }
    }
    for (int i = 0; i < SERVO_COUNT; i++)
        meter_reset(&r->servo[i]);
    meter_reset(&r->buzzer);
    for (int i = 0; i < RGB_COUNT; i++)
        for (int c = 0; c < 3; c++)
            meter_reset(&r->rgb[i][c]);
}

void robot_perturb(robot_t *r, int wheel, int ticks) {
    r->wheel[wheel].pos += 2.0 * ticks;
}

void robot_state_json(robot_t *r, jbuf_t *b) {
    uint64_t now = r->avr->cycle;
    jb_printf(b, "\"motors\": [");
    for (int i = 0; i < MOTOR_COUNT; i++)
        jb_printf(b, "%s%d", i ? ", " : "", r->wheel[i].signed_duty);
    jb_printf(b, "], \"motors_changed_ms\": [");
    for (int i = 0; i < MOTOR_COUNT; i++)
        jb_printf(b, "%s%.3f", i ? ", " : "", cycles_ms(r->wheel[i].changed_at));
    jb_printf(b, "], \"wheels\": [");
    for (int i = 0; i < ENCODER_COUNT && i < MOTOR_COUNT; i++)
        jb_printf(b, "%s{\"count\": %lld, \"ticks_per_s\": %.1f}", i ? ", " : "",
                  (long long)r->wheel[i].count, r->wheel[i].tps);
    jb_printf(b, "], \"servos\": [");
    for (int i = 0; i < SERVO_COUNT; i++) {
        const meter_t *m = &r->servo[i];
        // A servo channel is "on" while its 20 ms frame keeps coming.
        bool live = m->seen && m->high && now - m->rise < 60 * CYCLES_PER_MS;
        jb_printf(b, "%s%d", i ? ", " : "", live ? (int)lround(m->high / (double)CYCLES_PER_US) : 0);
    }
    const meter_t *bz = &r->buzzer;
    bool on = bz->seen && bz->burst_period && now - bz->last_edge <= bz->gap;
    // Like the emulator: the frequency while sounding, 0 when silent.
    int freq = on ? (int)lround(SIM_FREQ / (double)bz->burst_period) : 0;
    jb_printf(b, "], \"buzzer\": {\"freq_hz\": %d, \"on\": %s, \"beeps\": %u, \"edges\": %u}", freq,
              on ? "true" : "false", bz->bursts, bz->rises);
    jb_printf(b, ", \"rgb\": [");
    for (int i = 0; i < RGB_COUNT; i++) {
        jb_printf(b, "%s[", i ? ", " : "");
        for (int c = 0; c < 3; c++)
            jb_printf(b, "%s%ld", c ? ", " : "", lround(output_duty(r->avr, RGB_PINS[i][c], &r->rgb[i][c], now) * 255.0));
        jb_printf(b, "]");
    }
    jb_printf(b, "]");
}
