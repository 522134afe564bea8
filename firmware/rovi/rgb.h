// rgb.h: PWM RGB LEDs on the pins of board.h. The link side is in hal.h.
#pragma once

void rgb_begin();
