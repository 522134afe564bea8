// fake_hal.cpp: hal.h on the host (see fake_hal.h).
#include "fake_hal.h"
#include <string.h>
#include "hal.h"

FakeHal hal;

uint32_t hal_millis() { return hal.now_ms; }
uint32_t hal_micros() { return hal.now_ms * 1000u; }

int16_t serial_read() {
  if (hal.rx.empty()) return -1;
  uint8_t b = hal.rx.front();
  hal.rx.pop_front();
  return b;
}
uint16_t serial_tx_free() {
  // The test drains tx between polls, so the whole capacity is free at the start of each.
  return hal.tx.size() >= hal.tx_capacity ? 0 : (uint16_t)(hal.tx_capacity - hal.tx.size());
}
void serial_write(const uint8_t* p, uint8_t n) { hal.tx.insert(hal.tx.end(), p, p + n); }
uint16_t serial_rx_overruns() { return hal.rx_overruns; }

void motors_command(uint8_t mode, const int16_t* values, uint8_t count) {
  hal.motor_mode = mode;
  for (uint8_t i = 0; i < MOTOR_COUNT; i++) hal.motor_values[i] = i < count ? values[i] : 0;
  hal.motor_commands++;
}
void motors_stop() {
  for (uint8_t i = 0; i < MOTOR_COUNT; i++) hal.motor_values[i] = 0;
  hal.motor_stops++;
}
bool motors_active() {
  for (uint8_t i = 0; i < MOTOR_COUNT; i++) {
    if (hal.motor_values[i]) return true;
  }
  return false;
}
void motors_set_pid(uint16_t kp, uint16_t ki, uint16_t kd, uint8_t period) {
  hal.pid[0] = kp;
  hal.pid[1] = ki;
  hal.pid[2] = kd;
  hal.pid[3] = period;
}
void encoders_reset(uint8_t mask) {
  hal.encoder_resets = mask;
  for (uint8_t i = 0; i < ENCODER_COUNT; i++) {
    if (mask & (1 << i)) hal.encoder_counts[i] = 0;
  }
}
uint32_t encoders_sample(int32_t* counts, int16_t* speeds) {
  for (uint8_t i = 0; i < ENCODER_COUNT; i++) {
    counts[i] = hal.encoder_counts[i];
    speeds[i] = hal.encoder_speeds[i];
  }
  return hal.now_ms * 1000u;
}
void buzzer_play(uint16_t f, uint16_t on, uint16_t off, uint8_t repeat) {
  hal.beeps++;
  hal.beep[0] = f;
  hal.beep[1] = on;
  hal.beep[2] = off;
  hal.beep[3] = repeat;
}
void buzzer_stop() { hal.buzzer_stops++; }
void rgb_set(uint8_t i, uint8_t r, uint8_t g, uint8_t b) {
  hal.rgb[i][0] = r;
  hal.rgb[i][1] = g;
  hal.rgb[i][2] = b;
  hal.rgb_sets++;
}
void servos_move(uint8_t id, uint16_t pulse, uint16_t duration) {
  hal.servo_pulse[id] = pulse;
  hal.servo_duration[id] = duration;
  hal.servo_moves++;
}
void servos_hold() { hal.servo_holds++; }
void sonar_set_rgb(const uint8_t* regs) {
  memcpy(hal.sonar_rgb, regs, sizeof(hal.sonar_rgb));
  hal.sonar_rgb_sets++;
}
uint8_t sonar_latest(uint32_t* t_ms, uint16_t* mm) {
  *t_ms = hal.now_ms;
  *mm = hal.sonar_mm;
  return hal.sonar_status;
}
uint16_t sonar_failures() { return hal.sonar_fail_count; }
