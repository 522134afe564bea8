// rgb.cpp: common-cathode RGB LEDs, one analogWrite per colour.
#include <Arduino.h>
#include "board.h"
#include "hal.h"
#include "rgb.h"

void rgb_begin() {
  for (uint8_t i = 0; i < RGB_COUNT; i++) {
    for (uint8_t c = 0; c < 3; c++) {
      pinMode(RGB_PINS[i][c], OUTPUT);
      digitalWrite(RGB_PINS[i][c], LOW);
    }
  }
}

void rgb_set(uint8_t index, uint8_t r, uint8_t g, uint8_t b) {
  if (index >= RGB_COUNT) return;
  analogWrite(RGB_PINS[index][0], r);
  analogWrite(RGB_PINS[index][1], g);
  analogWrite(RGB_PINS[index][2], b);
}
