// safety.cpp: reset cause and watchdog.
//
// MCUSR is read and cleared in .init3, before the C runtime and the core's init(): after a
// watchdog reset the watchdog stays enabled with its shortest timeout and would reset the board
// again during start-up unless it is switched off first.
// The Mega's stk500v2 bootloader clears MCUSR itself before starting the sketch, so on a real
// board a watchdog reset is also recognised by a marker in .noinit RAM (which survives a
// reset): a Timer3 overflow interrupt (the core already runs Timer3 for PWM, ~490 Hz) writes it
// when the loop has not come back for WATCHDOG_MARK_MS, shortly before the watchdog fires.
// The watchdog itself stays in plain reset mode, so it resets the board even when the hang has
// interrupts disabled.
#include <Arduino.h>
#include <avr/wdt.h>
#include "board.h"
#include "config.h"
#include "safety.h"

#define WDT_MARKER 0x57444F47UL  // "WDOG"
// TIMER3_OVF_PER_S: board.h, which also keeps every sketch file off Timer3's prescaler.
#define MARK_TICKS ((uint8_t)((uint32_t)WATCHDOG_MARK_MS * TIMER3_OVF_PER_S / 1000))
static_assert((uint32_t)WATCHDOG_MARK_MS * TIMER3_OVF_PER_S / 1000 < 255, "stall count fits a byte");

static uint8_t mcusr_at_boot __attribute__((section(".noinit")));
static volatile uint32_t wdt_marker __attribute__((section(".noinit")));
static volatile uint8_t stall_ticks;
static uint8_t reset_cause;

void safety_read_mcusr() __attribute__((naked, used, section(".init3")));
void safety_read_mcusr() {
  mcusr_at_boot = MCUSR;
  MCUSR = 0;
  wdt_disable();
}

ISR(TIMER3_OVF_vect) {
  if (stall_ticks < MARK_TICKS) {
    stall_ticks++;
  } else {
    wdt_marker = WDT_MARKER;
  }
}

uint8_t safety_reset_cause() { return reset_cause; }

void safety_begin() {
  reset_cause = mcusr_at_boot & 0x1F;
  // MCUSR naming another cause (no bootloader ate it) makes a marker stale: a loop stall
  // followed by a reset before the watchdog fired. With the bootloader MCUSR reads 0: the
  // marker is then the only evidence, and without it the cause is reported as 0 (unknown).
  const uint8_t other = _BV(PORF) | _BV(EXTRF) | _BV(BORF);  // = ResetCause POWER_ON, EXTERNAL, BROWN_OUT
  if (wdt_marker == WDT_MARKER && !(reset_cause & other)) reset_cause |= rovi::ResetCause::WATCHDOG;
  wdt_marker = 0;
  stall_ticks = 0;
  TIMSK3 |= _BV(TOIE3);
  wdt_enable(WATCHDOG_TIMEOUT);
}

void safety_kick() {
  wdt_reset();
  stall_ticks = 0;
  // The loop stalled long enough to leave the marker but came back: not a watchdog reset.
  if (wdt_marker) wdt_marker = 0;
}
