// fake_hal.h: the hardware of hal.h as plain state, for the host tests and the fuzzer.
// Time is a fake clock the test sets; serial is two byte queues; actuators record calls.
#pragma once
#include <stdint.h>
#include <deque>
#include <vector>
#include "board.h"

struct FakeHal {
  uint32_t now_ms = 0;
  std::deque<uint8_t> rx;
  std::vector<uint8_t> tx;
  uint16_t tx_capacity = 255;   // like the AVR ring; tests shrink it to model a full ring
  uint16_t rx_overruns = 0;

  uint8_t motor_mode = 0;
  int16_t motor_values[MOTOR_COUNT] = {};
  int motor_commands = 0;
  int motor_stops = 0;
  uint16_t pid[4] = {};
  uint8_t encoder_resets = 0;
  int32_t encoder_counts[ENCODER_COUNT] = {};
  int16_t encoder_speeds[ENCODER_COUNT] = {};
  int beeps = 0;
  int buzzer_stops = 0;
  uint16_t beep[4] = {};
  uint8_t rgb[RGB_COUNT][3] = {};
  int rgb_sets = 0;
  uint16_t servo_pulse[SERVO_COUNT] = {};
  uint16_t servo_duration[SERVO_COUNT] = {};
  int servo_moves = 0;
  int servo_holds = 0;
  uint8_t sonar_rgb[13] = {};
  int sonar_rgb_sets = 0;
  uint8_t sonar_status = 0;
  uint16_t sonar_mm = 0;
  uint16_t sonar_fail_count = 0;

  void reset() { *this = FakeHal(); }
};

extern FakeHal hal;
