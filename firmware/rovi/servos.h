// servos.h: up to SERVO_COUNT PWM servos on Timer5. The link side is in hal.h.
#pragma once
#include <stdint.h>

void servos_begin();
// Steps the interpolated moves every SERVO_UPDATE_MS.
void servos_update(uint32_t now_ms);
