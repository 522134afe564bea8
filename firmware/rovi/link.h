// link.h: the rovi link session (protocol/PROTOCOL.md sections 3-6): sequence and acks, the
// handshake, dispatch to the hardware modules, deadman, latched shutdown and telemetry.
// Hardware-free (see hal.h): the host tests drive it with a fake clock and fake hardware.
#pragma once
#include <stdint.h>
#include "config.h"
#include "frame.h"

struct LinkState {
  bool session;              // a HELLO has been received since boot
  uint8_t expected;          // next host sequence to execute; the seq of every MCU frame
  uint8_t shutdown;          // rovi::ShutdownReason, latched until a good HELLO
  uint8_t reset_cause;       // MCUSR bits at boot (rovi::ResetCause)
  bool sonar_present;        // sonar answered at boot
  uint16_t link_timeout_ms;
  uint16_t period_ms[3];     // ENCODERS, SONAR, STATUS; 0 = off
  uint32_t due_ms[3];
  uint32_t last_rx_ms;       // last valid host frame
  bool deadman_armed;        // a valid frame came since the last trip
  bool deadman_stopped;      // STATUS flag bit0: tripped, cleared by the next SET_MOTORS
  uint16_t dropped;
  uint16_t deadman_trips;
  uint16_t loop_max_us;
  uint32_t loop_overrun_us;  // an overrun to report, 0 = none
  uint16_t overruns_reported;
  uint8_t sonar_status;      // last sonar status seen, for SONAR_FAULT on a change
  uint8_t pending_acks[LINK_PENDING_ACKS];
  uint8_t pending_count;
  uint32_t error_ms[8];      // last time each ERROR code was sent
};

// Boot: remember the reset cause, enter shutdown BOOT (or WATCHDOG) and announce IDENTIFY.
void link_init(uint8_t reset_cause, bool sonar_present);
// One loop iteration: take frames (while the transmit ring has room for their answers), run
// the deadman, send due telemetry and the acks left over.
void link_poll();
// The loop reports each iteration's duration for STATUS loop_max_us and LOOP_OVERRUN.
void link_loop_time(uint32_t us);
const LinkState& link_state();
