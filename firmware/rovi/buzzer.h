// buzzer.h: non-blocking beep patterns. The link side is in hal.h.
#pragma once
#include <stdint.h>

void buzzer_begin();
void buzzer_update(uint32_t now_ms);
