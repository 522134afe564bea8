// buzzer.cpp: freq/on/off/repeat patterns stepped from loop(); tone() makes the square wave on
// Timer2, so nothing here waits.
#include <Arduino.h>
#include "board.h"
#include "config.h"
#include "buzzer.h"
#include "hal.h"

static uint16_t freq;
static uint16_t on_ms;
static uint16_t off_ms;
static uint8_t remaining;  // beeps still to start after the current one
static bool sounding;
static bool active;
static uint32_t phase_end_ms;

void buzzer_begin() {
  pinMode(BUZZER_PIN, OUTPUT);
  digitalWrite(BUZZER_PIN, LOW);
}

static void start_beep(uint32_t now) {
  tone(BUZZER_PIN, freq);
  sounding = true;
  phase_end_ms = now + on_ms;
}

void buzzer_play(uint16_t freq_hz, uint16_t on, uint16_t off, uint8_t repeat) {
  freq = freq_hz < BUZZER_MIN_HZ ? BUZZER_MIN_HZ : freq_hz;
  on_ms = on;
  off_ms = off;
  remaining = repeat - 1;
  active = true;
  start_beep(millis());
}

void buzzer_stop() {
  if (sounding) noTone(BUZZER_PIN);
  sounding = false;
  active = false;
}

void buzzer_update(uint32_t now) {
  if (!active || (int32_t)(now - phase_end_ms) < 0) return;
  if (sounding) {
    noTone(BUZZER_PIN);
    sounding = false;
    if (remaining == 0) {
      active = false;
      return;
    }
    phase_end_ms = now + off_ms;
    return;
  }
  remaining--;
  start_beep(now);
}
