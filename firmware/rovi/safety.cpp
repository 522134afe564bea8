// safety.cpp: reset cause and watchdog.
//
// MCUSR is read and cleared in .init3, before the C runtime and the core's init(): after a
// watchdog reset the watchdog stays enabled with its shortest timeout and would reset the board
// again during start-up unless it is switched off first.
// The Mega's stk500v2 bootloader clears MCUSR itself before starting the sketch, so on a real
// board a watchdog reset is also recognised by a marker that the watchdog interrupt leaves in
// .noinit RAM: the watchdog runs in interrupt-then-reset mode, the first timeout writes the
// marker, the second resets.
#include <Arduino.h>
#include <avr/wdt.h>
#include "config.h"
#include "safety.h"

#define WDT_MARKER 0x57444F47UL  // "WDOG"

static uint8_t mcusr_at_boot __attribute__((section(".noinit")));
static volatile uint32_t wdt_marker __attribute__((section(".noinit")));
static uint8_t reset_cause;

void safety_read_mcusr() __attribute__((naked, used, section(".init3")));
void safety_read_mcusr() {
  mcusr_at_boot = MCUSR;
  MCUSR = 0;
  wdt_disable();
}

ISR(WDT_vect) { wdt_marker = WDT_MARKER; }

uint8_t safety_reset_cause() { return reset_cause; }

static void watchdog_arm() {
  uint8_t prescaler = (WATCHDOG_TIMEOUT & 7) | ((WATCHDOG_TIMEOUT & 8) ? _BV(WDP3) : 0);
  uint8_t sreg = SREG;
  cli();
  wdt_reset();
  WDTCSR = _BV(WDCE) | _BV(WDE);
  WDTCSR = _BV(WDIE) | _BV(WDE) | prescaler;
  SREG = sreg;
}

void safety_begin() {
  reset_cause = mcusr_at_boot & 0x1F;
  if (wdt_marker == WDT_MARKER) reset_cause |= rovi::ResetCause::WATCHDOG;
  wdt_marker = 0;
  watchdog_arm();
}

void safety_kick() {
  wdt_reset();
  // The interrupt fired (a stall of one timeout) but the loop came back: not a reset after all.
  if (!(WDTCSR & _BV(WDIE))) {
    wdt_marker = 0;
    watchdog_arm();
  }
}
