// sonar.h: the Hiwonder I2C ultrasonic sensor. The link side is in hal.h.
#pragma once
#include <stdint.h>

// Starts the bus and probes the sensor once (bounded by the bus timeout); true when it answered.
bool sonar_begin();
// Steps the poll: starts a transfer when one is due and collects the outcome of the running
// one. Never waits for the bus.
void sonar_update(uint32_t now_ms);
