// servos.cpp: servo pulses from a Timer5 compare ISR, one servo after the other in a
// SERVO_FRAME_US frame (the scheme of the Arduino Servo library, which Debian's core lacks).
// The ISR only raises and lowers pins; moves are interpolated in loop(). An ESC on a channel
// is just a servo: arming is holding 1000 us, which the host asks for like any other pulse.
// A channel sends no pulses until its first command, which goes straight to its target (the
// position before it is unknown): after a reset an armed ESC sees its signal stop instead of
// a made-up pulse.
#include <Arduino.h>
#include <util/atomic.h>
#include "board.h"
#include "config.h"
#include "hal.h"
#include "servos.h"

// Timer5 at F_CPU / 8: two ticks per microsecond.
#define TICKS_PER_US 2

static volatile uint16_t pulse_ticks[SERVO_COUNT];
static volatile uint8_t active_mask;  // bit n: servo n has been commanded and pulses
static_assert(SERVO_COUNT <= 8, "active_mask has a bit per servo");
static volatile uint8_t* port_out[SERVO_COUNT];
static uint8_t pin_mask[SERVO_COUNT];

struct Move {
  uint16_t from_us;
  uint16_t to_us;
  uint16_t now_us;
  uint16_t duration_ms;
  uint32_t start_ms;
  bool moving;
};
static Move moves[SERVO_COUNT];
static uint32_t next_update_ms;

static void set_pulse(uint8_t i, uint16_t us) {
  moves[i].now_us = us;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { pulse_ticks[i] = (us - SERVO_TRIM_US) * TICKS_PER_US; }
}

ISR(TIMER5_COMPA_vect) {
  static int8_t channel = -1;
  if (channel < 0) {
    TCNT5 = 0;
  } else {
    *port_out[channel] &= (uint8_t)~pin_mask[channel];
  }
  channel++;
  if (channel < SERVO_COUNT) {
    if (active_mask & (1 << channel)) *port_out[channel] |= pin_mask[channel];
    OCR5A = TCNT5 + pulse_ticks[channel];
    return;
  }
  // Rest of the frame: no pulse until the next one starts.
  uint16_t frame = (uint16_t)SERVO_FRAME_US * TICKS_PER_US;
  uint16_t t = TCNT5;
  OCR5A = (t + 8 < frame) ? frame : (uint16_t)(t + 8);
  channel = -1;
}

void servos_begin() {
  for (uint8_t i = 0; i < SERVO_COUNT; i++) {
    pinMode(SERVO_PINS[i], OUTPUT);
    digitalWrite(SERVO_PINS[i], LOW);
    port_out[i] = portOutputRegister(digitalPinToPort(SERVO_PINS[i]));
    pin_mask[i] = digitalPinToBitMask(SERVO_PINS[i]);
    moves[i].moving = false;
    set_pulse(i, rovi::SERVO_CENTER_US);  // slot length only: the pin stays low until commanded
  }
  // The core's init() put Timer5 in 8-bit PWM mode; take it over in normal mode.
  TCCR5A = 0;
  TCCR5B = _BV(CS51);
  TCNT5 = 0;
  OCR5A = 100;
  TIFR5 = _BV(OCF5A);
  TIMSK5 |= _BV(OCIE5A);
  next_update_ms = millis();
}

void servos_move(uint8_t id, uint16_t pulse_us, uint16_t duration_ms) {
  if (id >= SERVO_COUNT) return;
  Move& m = moves[id];
  if (duration_ms == 0 || !(active_mask & (1 << id))) {
    m.moving = false;
    set_pulse(id, pulse_us);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { active_mask |= (uint8_t)(1 << id); }
    return;
  }
  m.from_us = m.now_us;
  m.to_us = pulse_us;
  m.duration_ms = duration_ms;
  m.start_ms = millis();
  m.moving = true;
}

void servos_hold() {
  for (uint8_t i = 0; i < SERVO_COUNT; i++) moves[i].moving = false;
}

void servos_update(uint32_t now) {
  if ((int32_t)(now - next_update_ms) < 0) return;
  next_update_ms = now + SERVO_UPDATE_MS;
  for (uint8_t i = 0; i < SERVO_COUNT; i++) {
    Move& m = moves[i];
    if (!m.moving) continue;
    uint32_t elapsed = now - m.start_ms;
    if (elapsed >= m.duration_ms) {
      m.moving = false;
      set_pulse(i, m.to_us);
      continue;
    }
    int32_t span = (int32_t)m.to_us - (int32_t)m.from_us;
    set_pulse(i, (uint16_t)((int32_t)m.from_us + span * (int32_t)elapsed / (int32_t)m.duration_ms));
  }
}
