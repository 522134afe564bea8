// sonar.cpp: polls the Hiwonder sonar (address and registers in board.h / DESIGN.md) at
// SONAR_POLL_MS through Wire. Wire waits for each transfer, so every operation has the bus
// timeout SONAR_I2C_TIMEOUT_US (reset the TWI on expiry): a missing sensor answers with a NACK
// (ABSENT), a stuck one times out (TIMEOUT), and neither stalls the loop for longer.
#include <Arduino.h>
#include <Wire.h>
#include "board.h"
#include "config.h"
#include "hal.h"
#include "sonar.h"

#define REG_DISTANCE 0x00
#define REG_RGB_MODE 0x02
#define RGB_REGS 13  // 0x02 mode, 0x03..0x08 two pixels, 0x09..0x0E breathing cycles

enum Step : uint8_t { STEP_IDLE, STEP_READ };

static uint8_t rgb_regs[RGB_REGS];
static bool rgb_pending;
static Step step = STEP_IDLE;
static uint32_t next_poll_ms;
static uint8_t status = rovi::SonarStatus::ABSENT;
static uint16_t distance_mm;
static uint32_t reading_ms;
static uint16_t failures;

// Wire's endTransmission codes: 2/3 address/data NACK, 5 timeout, 4 other bus error.
static uint8_t status_of(uint8_t wire_error) {
  if (wire_error == 0) return rovi::SonarStatus::OK;
  if (wire_error == 2 || wire_error == 3) return rovi::SonarStatus::ABSENT;
  return rovi::SonarStatus::TIMEOUT;
}

static void fail(uint8_t s) {
  status = s;
  reading_ms = millis();
  if (failures != 0xFFFF) failures++;
  step = STEP_IDLE;
}

static uint8_t select_register(uint8_t reg) {
  Wire.beginTransmission(SONAR_I2C_ADDRESS);
  Wire.write(reg);
  return Wire.endTransmission();
}

bool sonar_begin() {
  Wire.begin();
  Wire.setClock(SONAR_I2C_CLOCK_HZ);
  Wire.setWireTimeout(SONAR_I2C_TIMEOUT_US, true);
  status = status_of(select_register(REG_DISTANCE));
  // The first distance is read in the first loop iteration, so no reading of 0 goes out.
  if (status == rovi::SonarStatus::OK) step = STEP_READ;
  next_poll_ms = millis() + SONAR_POLL_MS;
  return status == rovi::SonarStatus::OK;
}

void sonar_set_rgb(const uint8_t* regs) {
  memcpy(rgb_regs, regs, RGB_REGS);
  rgb_pending = true;
}

static void write_rgb() {
  rgb_pending = false;
  Wire.beginTransmission(SONAR_I2C_ADDRESS);
  Wire.write(REG_RGB_MODE);
  Wire.write(rgb_regs, RGB_REGS);
  uint8_t s = status_of(Wire.endTransmission());
  if (s != rovi::SonarStatus::OK) fail(s);
}

void sonar_update(uint32_t now) {
  if (step == STEP_READ) {
    step = STEP_IDLE;
    Wire.clearWireTimeoutFlag();
    uint8_t n = Wire.requestFrom((uint8_t)SONAR_I2C_ADDRESS, (uint8_t)2);
    if (n != 2) {
      fail(Wire.getWireTimeoutFlag() ? rovi::SonarStatus::TIMEOUT : rovi::SonarStatus::ABSENT);
      return;
    }
    uint8_t lo = Wire.read();
    uint8_t hi = Wire.read();
    distance_mm = (uint16_t)(lo | (hi << 8));
    reading_ms = now;
    failures = 0;
    status = distance_mm > rovi::SONAR_MAX_MM ? rovi::SonarStatus::OUT_OF_RANGE : rovi::SonarStatus::OK;
    return;
  }
  if ((int32_t)(now - next_poll_ms) < 0) return;
  next_poll_ms += SONAR_POLL_MS;
  if ((int32_t)(now - next_poll_ms) >= 0) next_poll_ms = now + SONAR_POLL_MS;
  if (rgb_pending) {
    write_rgb();
    return;
  }
  uint8_t s = status_of(select_register(REG_DISTANCE));
  if (s != rovi::SonarStatus::OK) {
    fail(s);
    return;
  }
  step = STEP_READ;
}

uint8_t sonar_latest(uint32_t* t_ms, uint16_t* mm) {
  *t_ms = reading_ms;
  *mm = distance_mm;
  return status;
}

uint16_t sonar_failures() { return failures; }
