// i2c.h: interrupt-driven TWI master. A transfer is started from loop() and runs in the TWI
// interrupt; loop() polls for its outcome, so no caller ever waits for the bus.
#pragma once
#include <stdint.h>

enum I2cResult : uint8_t {
  I2C_BUSY = 0,  // transfer running (or the previous STOP not yet on the bus)
  I2C_DONE,      // every byte acknowledged; read data in i2c_data()
  I2C_NACK,      // the address or a data byte was not acknowledged: nobody there
  I2C_TIMEOUT,   // no progress within the timeout: bus or device stuck, TWI reset
  I2C_ERROR,     // bus error or lost arbitration
};

// timeout_us: a transfer (or a STOP) not finished after this is abandoned and the TWI reset.
void i2c_begin(uint32_t clock_hz, uint32_t timeout_us);
// Starts writing n bytes (n <= I2C_MAX_WRITE) or, when n is 0, reading `read` bytes
// (<= I2C_MAX_READ) from the 7-bit address. False when a transfer is still running.
bool i2c_start(uint8_t address, const uint8_t* data, uint8_t n, uint8_t read);
// The outcome of the last transfer; a BUSY transfer older than the timeout is abandoned.
I2cResult i2c_poll();
const uint8_t* i2c_data();
