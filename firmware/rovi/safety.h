// safety.h: reset cause and the AVR hardware watchdog.
#pragma once
#include <stdint.h>

// The reset cause bits (rovi::ResetCause, the AVR's MCUSR layout) captured before main().
uint8_t safety_reset_cause();
void safety_begin();
// Once per loop iteration: a loop that stops calling this resets the board.
void safety_kick();
