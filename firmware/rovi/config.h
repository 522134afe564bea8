// config.h: every buffer size, rate and timeout of the rovi firmware, named once.
// Protocol constants (MAX_WIRE_FRAME, RX_BUFFER, LINK_TIMEOUT_MS, ...) come from the generated
// messages.h and are not repeated here; pins live in board.h.
#pragma once
#include <stdint.h>
#include "protocol.h"

// ---- Firmware version, reported in IDENTIFY.
#define FW_MAJOR 0
#define FW_MINOR 1
#define FW_PATCH 0

// ---- Serial link (USART0, our own ISRs, see serial.cpp).
// `make -C firmware BAUD=115200` builds build/rovi-115200.elf for a host that cannot do 1 Mbaud.
#ifndef SERIAL_BAUD
#define SERIAL_BAUD rovi::DEFAULT_BAUD
#endif
// The receive ring is the protocol's receive window: the host keeps fewer unacked bytes than
// this in flight, so the ring cannot overflow while the loop keeps up.
#define SERIAL_RX_RING rovi::RX_BUFFER
// Transmit ring: room for a few full frames so telemetry and acks of one loop never wait.
#define SERIAL_TX_RING 256
// A host frame is only taken from the ring when the transmit ring has room for its worst-case
// answer (IDENTIFY + ERROR, or ACK + ERROR), so answers are never dropped and never block.
#define LINK_REPLY_ROOM (2 * rovi::MAX_WIRE_FRAME)
// OK acks held back within one loop iteration (a telemetry frame's seq acks them instead).
#define LINK_PENDING_ACKS 8
// A loop iteration longer than this is reported with ERROR LOOP_OVERRUN.
#define LOOP_OVERRUN_US 5000

// ---- Motors and the wheel PID (TICKS mode): defaults until SET_PID arrives, the derivative's
// filter and the ERROR rate limit come from protocol/spec.yaml (messages.h).

// ---- Servos (Timer5, prescaler 8: 0.5 us per tick).
#define SERVO_FRAME_US 20000
// Interpolated moves recompute the pulse this often: once per servo frame is all a servo sees.
#define SERVO_UPDATE_MS 10
// Taken off every pulse: the compare ISR lowers the pin this much after the match (entry
// latency and prologue; measured in simavr at 16 MHz).
#define SERVO_TRIM_US 4

// ---- Buzzer: tone() on Timer2 cannot go below this frequency.
#define BUZZER_MIN_HZ 31

// ---- Sonar on I2C (our interrupt-driven TWI master, i2c.cpp: the loop never waits on it).
#define SONAR_POLL_MS 50
#define SONAR_I2C_CLOCK_HZ 100000UL
// A transfer not finished after this is abandoned as TIMEOUT (the longest, the 15-byte
// SONAR_RGB write, takes 1.4 ms at 100 kHz).
#define SONAR_I2C_TIMEOUT_US 5000UL
// Largest transfers: register pointer + the 13 RGB registers; the 2-byte distance.
#define I2C_MAX_WRITE 14
#define I2C_MAX_READ 2

// ---- Watchdog: a loop stuck this long resets the board (boots into shutdown WATCHDOG).
#define WATCHDOG_TIMEOUT WDTO_250MS
// A loop stuck this long leaves the watchdog-reset marker (see safety.cpp); well inside the
// watchdog timeout, whose 128 kHz oscillator may run fast.
#define WATCHDOG_MARK_MS 150
