// i2c.cpp: TWI master driven by its interrupt (see i2c.h). The ISR steps through START,
// address, data and STOP and sets the outcome; i2c_poll() in loop() reads it and gives up on a
// transfer that stopped making progress, resetting the TWI so the next one starts clean.
//
// Resetting the TWI only frees the master's side. A slave interrupted in the middle of a byte
// it sends (a master reset, a glitch on SCL) keeps SDA low and waits for the clocks it still
// expects; no START can then be made, for ever. So a reset also clears the bus by hand: with
// the TWI off, SCL is clocked up to 9 times until the slave lets go of SDA (NXP UM10204, 3.1.16
// "bus clear"), then a STOP resets every slave's state machine. That takes at most
// (2 * 9 + 5) half periods = 115 us (plus port accesses) with interrupts on, once per
// timed-out transfer.
#include <Arduino.h>
#include <util/twi.h>
#include "board.h"
#include "config.h"
#include "i2c.h"

static_assert(I2C_SDA_PIN == SDA && I2C_SCL_PIN == SCL, "board.h names the TWI's own pins");

#define RECOVERY_CLOCKS 9   // a byte and its acknowledge: the most a slave can still expect
#define RECOVERY_HALF_US 5  // half an SCL period at 100 kHz

static volatile uint8_t buf[I2C_MAX_WRITE > I2C_MAX_READ ? I2C_MAX_WRITE : I2C_MAX_READ];
static volatile uint8_t sla;        // address << 1 | R/W
static volatile uint8_t count;      // bytes to write or read
static volatile uint8_t pos;
static volatile I2cResult result = I2C_DONE;
static uint32_t started_us;
static uint32_t timeout;

#define TWCR_GO (_BV(TWINT) | _BV(TWEN) | _BV(TWIE))

static void finish(I2cResult r, bool stop) {
  result = r;
  TWCR = stop ? (uint8_t)(_BV(TWINT) | _BV(TWEN) | _BV(TWSTO)) : (uint8_t)(_BV(TWINT) | _BV(TWEN));
}

ISR(TWI_vect) {
  switch (TW_STATUS) {
    case TW_START:
    case TW_REP_START:
      TWDR = sla;
      TWCR = TWCR_GO;
      break;
    case TW_MT_SLA_ACK:
    case TW_MT_DATA_ACK:
      if (pos < count) {
        TWDR = buf[pos++];
        TWCR = TWCR_GO;
      } else {
        finish(I2C_DONE, true);
      }
      break;
    case TW_MR_DATA_ACK:
      buf[pos++] = TWDR;
      // fall through: ask for the next byte, acknowledging all but the last
    case TW_MR_SLA_ACK:
      TWCR = (pos + 1 < count) ? (uint8_t)(TWCR_GO | _BV(TWEA)) : (uint8_t)TWCR_GO;
      break;
    case TW_MR_DATA_NACK:
      buf[pos++] = TWDR;
      finish(I2C_DONE, true);
      break;
    case TW_MT_SLA_NACK:
    case TW_MR_SLA_NACK:
    case TW_MT_DATA_NACK:
      finish(I2C_NACK, true);
      break;
    case TW_MT_ARB_LOST:
      finish(I2C_ERROR, false);
      break;
    default:  // bus error
      finish(I2C_ERROR, true);
      break;
  }
}

// One bus line as an open-drain port pin: driven low, or released to the pull-ups.
struct Line {
  volatile uint8_t* ddr;
  volatile uint8_t* port;
  volatile uint8_t* in;
  uint8_t bit;
};

static Line line_of(uint8_t pin) {
  uint8_t p = digitalPinToPort(pin);
  return {portModeRegister(p), portOutputRegister(p), portInputRegister(p), digitalPinToBitMask(pin)};
}

// No ISR writes port D (encoders only read it), so these read-modify-writes need no cli().
static void release(const Line& l) {
  *l.ddr &= (uint8_t)~l.bit;
  *l.port |= l.bit;
}

static void pull_low(const Line& l) {
  *l.port &= (uint8_t)~l.bit;
  *l.ddr |= l.bit;
}

static bool is_high(const Line& l) { return (*l.in & l.bit) != 0; }

// Bus clear, with the TWI off (the pins are plain port pins then).
static void clear_bus() {
  const Line scl = line_of(I2C_SCL_PIN), sda = line_of(I2C_SDA_PIN);
  release(sda);
  release(scl);
  delayMicroseconds(RECOVERY_HALF_US);
  for (uint8_t i = 0; i < RECOVERY_CLOCKS && !is_high(sda); i++) {
    pull_low(scl);
    delayMicroseconds(RECOVERY_HALF_US);
    release(scl);
    delayMicroseconds(RECOVERY_HALF_US);
  }
  // STOP: SDA rises while SCL is high.
  pull_low(scl);
  delayMicroseconds(RECOVERY_HALF_US);
  pull_low(sda);
  delayMicroseconds(RECOVERY_HALF_US);
  release(scl);
  delayMicroseconds(RECOVERY_HALF_US);
  release(sda);
  delayMicroseconds(RECOVERY_HALF_US);
}

static void reset_twi() {
  // Switching the TWI off drops whatever it was doing and hands the pins back to the port.
  TWCR = 0;
  clear_bus();
  TWCR = _BV(TWEN);
}

void i2c_begin(uint32_t clock_hz, uint32_t timeout_us) {
  timeout = timeout_us;
  // Internal pull-ups as the core's Wire does; the sonar board has its own as well.
  digitalWrite(SDA, HIGH);
  digitalWrite(SCL, HIGH);
  TWSR = 0;
  TWBR = (uint8_t)((F_CPU / clock_hz - 16) / 2);
  TWCR = _BV(TWEN);
  result = I2C_DONE;
}

bool i2c_start(uint8_t address, const uint8_t* data, uint8_t n, uint8_t read) {
  if (result == I2C_BUSY) return false;
  // A STOP still being sent also counts as busy (TWSTO clears once it is on the bus), unless
  // it has hung for the whole timeout: then the bus is stuck and the TWI starts over.
  if (TWCR & _BV(TWSTO)) {
    if (micros() - started_us < timeout) return false;
    reset_twi();
  }
  if (n > I2C_MAX_WRITE || read > I2C_MAX_READ || (n == 0 && read == 0)) return false;
  for (uint8_t i = 0; i < n; i++) buf[i] = data[i];
  sla = (uint8_t)((address << 1) | (n ? TW_WRITE : TW_READ));
  count = n ? n : read;
  pos = 0;
  result = I2C_BUSY;
  started_us = micros();
  TWCR = (uint8_t)(TWCR_GO | _BV(TWSTA));
  return true;
}

I2cResult i2c_poll() {
  I2cResult r = result;
  if (r != I2C_BUSY || micros() - started_us < timeout) return r;
  uint8_t sreg = SREG;
  cli();
  TWCR = 0;  // no TWI interrupt can change the outcome from here on
  result = I2C_TIMEOUT;
  SREG = sreg;
  reset_twi();  // interrupts on: the serial ISRs keep up during the bus clear
  return I2C_TIMEOUT;
}

const uint8_t* i2c_data() { return (const uint8_t*)buf; }
