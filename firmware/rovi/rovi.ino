// rovi firmware for the Arduino Mega 2560: the MCU half of the rovi link (protocol/PROTOCOL.md).
// Interrupt handlers only move bytes and count edges; loop() does the work and never waits:
// link (frames, acks, deadman, telemetry), wheel PID, servo moves, buzzer patterns, sonar polls.
// Pins are in board.h, sizes and timeouts in config.h, the protocol tables in messages.h.
#include "board.h"
#include "buzzer.h"
#include "config.h"
#include "encoders.h"
#include "hal.h"
#include "link.h"
#include "motors.h"
#include "rgb.h"
#include "safety.h"
#include "serial.h"
#include "servos.h"
#include "sonar.h"

uint32_t hal_millis() { return millis(); }
uint32_t hal_micros() { return micros(); }

void setup() {
  motors_begin();
  encoders_begin();
  buzzer_begin();
  rgb_begin();
  servos_begin();
  bool sonar = sonar_begin();
  serial_begin(SERIAL_BAUD);
  safety_begin();
  link_init(safety_reset_cause(), sonar);
}

void loop() {
  uint32_t start_us = micros();
  safety_kick();
  uint32_t now = millis();
  link_poll();
  motors_update(now);
  servos_update(now);
  buzzer_update(now);
  sonar_update(now);
  link_loop_time(micros() - start_us);
}
