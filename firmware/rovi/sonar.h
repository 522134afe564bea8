// sonar.h: the Hiwonder I2C ultrasonic sensor. The link side is in hal.h.
#pragma once
#include <stdint.h>

// Starts the bus and probes the sensor once; true when it answered.
bool sonar_begin();
// One bus step per call when due: a register-pointer write and a read in separate loop
// iterations, so the loop never waits for a whole transaction.
void sonar_update(uint32_t now_ms);
