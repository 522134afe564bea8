// sonar.cpp: polls the Hiwonder sonar (address in board.h, registers in sonar_regs.h) every
// SONAR_POLL_MS over the interrupt-driven TWI master: write the register pointer, then read the
// 2-byte distance (low byte first), each a transfer of its own. A missing sensor answers with
// a NACK (ABSENT), a stuck one times out (TIMEOUT); SONAR_RGB register writes take the next
// free slot.
#include <Arduino.h>
#include "board.h"
#include "config.h"
#include "hal.h"
#include "i2c.h"
#include "sonar.h"
#include "sonar_regs.h"

#define REG_DISTANCE SONAR_REG_DISTANCE
#define REG_RGB_MODE SONAR_REG_RGB_MODE
#define RGB_REGS SONAR_RGB_REGS
#define SONAR_PROBES 2  // at boot: a probe, and one more after a bus clear

// STEP_WANT_READ: the pointer is written; the read starts as soon as the STOP is on the bus.
enum Step : uint8_t { STEP_IDLE, STEP_SELECT, STEP_WANT_READ, STEP_READ, STEP_RGB };

static uint8_t rgb_regs[RGB_REGS];
static bool rgb_pending;
static Step step = STEP_IDLE;
static uint32_t next_poll_ms;
static uint8_t status = rovi::SonarStatus::ABSENT;
static uint16_t distance_mm;
static uint32_t reading_ms;
static uint16_t failures;

static uint8_t status_of(I2cResult r) {
  if (r == I2C_DONE) return rovi::SonarStatus::OK;
  if (r == I2C_NACK) return rovi::SonarStatus::ABSENT;
  return rovi::SonarStatus::TIMEOUT;
}

static void fail(I2cResult r, uint32_t now) {
  status = status_of(r);
  reading_ms = now;
  if (failures != 0xFFFF) failures++;
}

static bool start_select() {
  static const uint8_t reg = REG_DISTANCE;
  return i2c_start(SONAR_I2C_ADDRESS, &reg, 1, 0);
}

bool sonar_begin() {
  i2c_begin(SONAR_I2C_CLOCK_HZ, SONAR_I2C_TIMEOUT_US);
  I2cResult r = I2C_TIMEOUT;
  // Setup may wait: IDENTIFY has to say whether the sonar is there. A sensor that the reset
  // which brought us here cut off mid-byte still holds SDA: the first probe times out, the bus
  // clear after it frees the sensor, so a timeout is asked again once (a NACK is final).
  for (uint8_t probe = 0; probe < SONAR_PROBES && r == I2C_TIMEOUT; probe++) {
    if (start_select()) {
      while ((r = i2c_poll()) == I2C_BUSY) {
      }
    }
  }
  status = status_of(r);
  next_poll_ms = millis() + SONAR_POLL_MS;
  if (r != I2C_DONE) return false;
  // The first distance is read in the first loop iteration, so no reading of 0 goes out.
  step = STEP_SELECT;
  return true;
}

void sonar_set_rgb(const uint8_t* regs) {
  memcpy(rgb_regs, regs, RGB_REGS);
  rgb_pending = true;
}

void sonar_update(uint32_t now) {
  if (step == STEP_WANT_READ) {
    if (i2c_start(SONAR_I2C_ADDRESS, 0, 0, 2)) step = STEP_READ;
    return;
  }
  if (step != STEP_IDLE) {
    I2cResult r = i2c_poll();
    if (r == I2C_BUSY) return;
    Step done = step;
    step = STEP_IDLE;
    if (r != I2C_DONE) {
      fail(r, now);
      return;
    }
    if (done == STEP_SELECT) {
      step = STEP_WANT_READ;
      return;
    }
    if (done == STEP_READ) {
      const uint8_t* d = i2c_data();
      distance_mm = (uint16_t)(d[0] | (d[1] << 8));
      reading_ms = now;
      failures = 0;
      status = distance_mm > rovi::SONAR_MAX_MM ? rovi::SonarStatus::OUT_OF_RANGE : rovi::SonarStatus::OK;
    }
    return;
  }
  if ((int32_t)(now - next_poll_ms) < 0) return;
  next_poll_ms += SONAR_POLL_MS;
  if ((int32_t)(now - next_poll_ms) >= 0) next_poll_ms = now + SONAR_POLL_MS;
  if (rgb_pending) {
    uint8_t out[RGB_REGS + 1];
    out[0] = REG_RGB_MODE;
    memcpy(out + 1, rgb_regs, RGB_REGS);
    if (i2c_start(SONAR_I2C_ADDRESS, out, sizeof(out), 0)) {
      rgb_pending = false;
      step = STEP_RGB;
    }
    return;
  }
  if (start_select()) step = STEP_SELECT;
}

uint8_t sonar_latest(uint32_t* t_ms, uint16_t* mm) {
  *t_ms = reading_ms;
  *mm = distance_mm;
  return status;
}

uint16_t sonar_failures() { return failures; }
