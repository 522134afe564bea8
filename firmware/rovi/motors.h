// motors.h: H-bridge outputs and the wheel PID (TICKS mode). The link side is in hal.h.
#pragma once
#include <stdint.h>

void motors_begin();
// Runs the speed sample and the PID at the SET_PID period; cheap when not due.
void motors_update(uint32_t now_ms);
