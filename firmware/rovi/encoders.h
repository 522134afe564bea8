// encoders.h: quadrature encoders on external interrupts. The link side is in hal.h.
#pragma once
#include <stdint.h>

void encoders_begin();
// Speed sample for the PID: ticks/s per wheel since the previous call; returns the elapsed
// seconds (0 on the first call).
float encoders_measure(int16_t* ticks_per_s);
