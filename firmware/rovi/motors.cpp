// motors.cpp: PWM + DIR H-bridge channels and an MCU wheel PID at a fixed period.
// PWM mode writes the setpoint straight to the bridge; TICKS mode closes the loop on the
// encoder speed measured over the same period.
#include <Arduino.h>
#include "board.h"
#include "config.h"
#include "encoders.h"
#include "hal.h"
#include "motors.h"

static uint8_t mode = rovi::MotorMode::PWM;
static int16_t setpoint[MOTOR_COUNT];
static int16_t output[MOTOR_COUNT];
static float integral[MOTOR_COUNT];
static int16_t prev_measured[MOTOR_COUNT];
static float d_filtered[MOTOR_COUNT];
static bool primed[MOTOR_COUNT];
static float kp = rovi::PID_DEFAULT_KP_MILLI / 1000.0f;
static float ki = rovi::PID_DEFAULT_KI_MILLI / 1000.0f;
static float kd = rovi::PID_DEFAULT_KD_MILLI / 1000.0f;
static uint8_t period_ms = rovi::PID_DEFAULT_PERIOD_MS;
static uint32_t next_ms;

static void write_bridge(uint8_t ch, int16_t pwm) {
  output[ch] = pwm;
  int16_t v = pwm * MOTOR_POLARITY[ch];
  // Both inputs low = coast at 0: no braking current through a stalled wheel.
  digitalWrite(MOTOR_IN1_PINS[ch], v > 0 ? HIGH : LOW);
  digitalWrite(MOTOR_IN2_PINS[ch], v < 0 ? HIGH : LOW);
  analogWrite(MOTOR_PWM_PINS[ch], (uint8_t)(v < 0 ? -v : v));
}

static void reset_pid(uint8_t ch) {
  integral[ch] = 0;
  d_filtered[ch] = 0;
  primed[ch] = false;
}

void motors_begin() {
  for (uint8_t ch = 0; ch < MOTOR_COUNT; ch++) {
    pinMode(MOTOR_IN1_PINS[ch], OUTPUT);
    pinMode(MOTOR_IN2_PINS[ch], OUTPUT);
    pinMode(MOTOR_PWM_PINS[ch], OUTPUT);
    write_bridge(ch, 0);
  }
  next_ms = millis();
}

void motors_command(uint8_t new_mode, const int16_t* values, uint8_t count) {
  if (new_mode != mode) {
    for (uint8_t ch = 0; ch < MOTOR_COUNT; ch++) reset_pid(ch);
  }
  mode = new_mode;
  for (uint8_t ch = 0; ch < MOTOR_COUNT; ch++) {
    setpoint[ch] = ch < count ? values[ch] : 0;
    if (mode == rovi::MotorMode::PWM) write_bridge(ch, setpoint[ch]);
    else if (setpoint[ch] == 0) {
      reset_pid(ch);
      write_bridge(ch, 0);
    }
  }
}

void motors_stop() {
  mode = rovi::MotorMode::PWM;
  for (uint8_t ch = 0; ch < MOTOR_COUNT; ch++) {
    setpoint[ch] = 0;
    reset_pid(ch);
    write_bridge(ch, 0);
  }
}

bool motors_active() {
  for (uint8_t ch = 0; ch < MOTOR_COUNT; ch++) {
    if (setpoint[ch] != 0) return true;
  }
  return false;
}

void motors_set_pid(uint16_t kp_milli, uint16_t ki_milli, uint16_t kd_milli, uint8_t new_period_ms) {
  kp = kp_milli / 1000.0f;
  ki = ki_milli / 1000.0f;
  kd = kd_milli / 1000.0f;
  period_ms = new_period_ms;
  for (uint8_t ch = 0; ch < MOTOR_COUNT; ch++) reset_pid(ch);
}

// The discrete law the emulator mirrors (daemon/rovi/link/emucore.py, wheel_pid_step): P and I on
// the error, D on the measurement through a first-order low-pass of PID_D_FILTER_MS. The speed is
// a count difference over one period, quantised to 1/period ticks/s, so a raw derivative jumps by
// a whole quantum per period (bang-bang output); on the measurement a setpoint step kicks nothing.
static int16_t pid_step(uint8_t ch, int16_t measured, float dt) {
  float error = (float)setpoint[ch] - (float)measured;
  float p = kp * error;
  integral[ch] += error * dt;
  // Anti-windup: the integral term alone never asks for more than full scale.
  if (ki > 0) {
    float limit = rovi::PWM_MAX / ki;
    if (integral[ch] > limit) integral[ch] = limit;
    if (integral[ch] < -limit) integral[ch] = -limit;
  }
  if (!primed[ch]) {
    prev_measured[ch] = measured;
    primed[ch] = true;
  }
  float raw = -((float)measured - (float)prev_measured[ch]) / dt;
  prev_measured[ch] = measured;
  d_filtered[ch] += (raw - d_filtered[ch]) * dt / (rovi::PID_D_FILTER_MS / 1000.0f + dt);
  float out = p + ki * integral[ch] + kd * d_filtered[ch];
  if (out > rovi::PWM_MAX) out = rovi::PWM_MAX;
  if (out < -(float)rovi::PWM_MAX) out = -(float)rovi::PWM_MAX;
  return (int16_t)out;
}

void motors_update(uint32_t now_ms) {
  if ((int32_t)(now_ms - next_ms) < 0) return;
  next_ms += period_ms;
  if ((int32_t)(now_ms - next_ms) >= 0) next_ms = now_ms + period_ms;
  int16_t speed[ENCODER_COUNT];
  float dt = encoders_measure(speed);
  if (mode != rovi::MotorMode::TICKS || dt <= 0) return;
  for (uint8_t ch = 0; ch < MOTOR_COUNT; ch++) {
    if (setpoint[ch] == 0) continue;
    int16_t measured = ch < ENCODER_COUNT ? speed[ch] : 0;
    write_bridge(ch, pid_step(ch, measured, dt));
  }
}
