// serial.h: USART0 with our own interrupt handlers (the core's HardwareSerial is not used: its
// receive ring is 64 bytes and it cannot count lost bytes). The link side is in hal.h.
#pragma once
#include <stdint.h>

void serial_begin(uint32_t baud);
