// hal.h: what the link layer (link.cpp) needs from the rest of the firmware. The AVR modules
// (serial, motors, encoders, buzzer, rgb, servos, sonar) implement these; the host tests in
// firmware/host implement them with fakes, so link.cpp and frame.cpp build unchanged on both.
#pragma once
#include <stdint.h>

// ---- Clock.
uint32_t hal_millis();
uint32_t hal_micros();

// ---- Serial (serial.cpp): ring buffers filled and drained by the USART ISRs.
int16_t serial_read();          // next received byte, -1 when the ring is empty
uint16_t serial_tx_free();      // bytes that can be queued without waiting
void serial_write(const uint8_t* p, uint8_t n);  // caller checked serial_tx_free()
uint16_t serial_rx_overruns();  // bytes lost (ring full or USART data overrun), saturating

// ---- Motors (motors.cpp). Values were range-checked by the link.
void motors_command(uint8_t mode, const int16_t* values, uint8_t count);
void motors_stop();             // every channel to 0 (coast), PID reset
bool motors_active();           // a channel has a non-zero setpoint
void motors_set_pid(uint16_t kp_milli, uint16_t ki_milli, uint16_t kd_milli, uint8_t period_ms);

// ---- Encoders (encoders.cpp).
void encoders_reset(uint8_t mask);
// Latest sample: time, count and ticks/s per wheel (ENCODER_COUNT of them).
uint32_t encoders_sample(int32_t* counts, int16_t* ticks_per_s);

// ---- Buzzer, RGB, servos.
void buzzer_play(uint16_t freq_hz, uint16_t on_ms, uint16_t off_ms, uint8_t repeat);
void buzzer_stop();
void rgb_set(uint8_t index, uint8_t r, uint8_t g, uint8_t b);
void servos_move(uint8_t id, uint16_t pulse_us, uint16_t duration_ms);
void servos_hold();             // every servo stays at its current pulse

// ---- Sonar (sonar.cpp).
// regs: mode, r1 g1 b1, r2 g2 b2, six breathing cycles (registers 0x02..0x0E).
void sonar_set_rgb(const uint8_t* regs);
// Latest reading; returns its status (rovi::SonarStatus).
uint8_t sonar_latest(uint32_t* t_ms, uint16_t* mm);
uint16_t sonar_failures();      // consecutive failed polls, 0 after a good one
