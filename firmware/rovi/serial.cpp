// serial.cpp: USART0 receive and transmit rings. The ISRs only move bytes; link.cpp parses
// frames from the receive ring in loop() and queues whole frames for transmission.
#include <Arduino.h>
#include <avr/interrupt.h>
#include <util/atomic.h>
#include "config.h"
#include "hal.h"
#include "serial.h"

// uint8_t indices wrap by themselves on a 256-byte ring; one slot stays empty, so the ring
// holds 255 bytes, which is what the host may have in flight (fewer than RX_BUFFER).
static_assert(SERIAL_RX_RING == 256 && SERIAL_TX_RING == 256, "rings are indexed by uint8_t");

static volatile uint8_t rx_ring[SERIAL_RX_RING];
static volatile uint8_t rx_head;
static volatile uint8_t rx_tail;
static volatile uint16_t rx_lost;
static volatile uint8_t tx_ring[SERIAL_TX_RING];
static volatile uint8_t tx_head;
static volatile uint8_t tx_tail;

void serial_begin(uint32_t baud) {
  // U2X: the rounding the core uses, 0 % error at 250k/500k/1M.
  uint16_t ubrr = (uint16_t)((F_CPU / 4 / baud - 1) / 2);
  UCSR0A = _BV(U2X0);
  UBRR0H = (uint8_t)(ubrr >> 8);
  UBRR0L = (uint8_t)ubrr;
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);  // 8N1
  UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

ISR(USART0_RX_vect) {
  uint8_t status = UCSR0A;
  uint8_t byte = UDR0;
  uint8_t next = (uint8_t)(rx_head + 1);
  // Data overrun: the USART lost a byte before this one because the ISR came too late.
  if ((status & _BV(DOR0)) && rx_lost != 0xFFFF) rx_lost++;
  if (next == rx_tail) {
    if (rx_lost != 0xFFFF) rx_lost++;
    return;
  }
  rx_ring[rx_head] = byte;
  rx_head = next;
}

ISR(USART0_UDRE_vect) {
  if (tx_head == tx_tail) {
    UCSR0B &= (uint8_t)~_BV(UDRIE0);
    return;
  }
  UDR0 = tx_ring[tx_tail];
  tx_tail = (uint8_t)(tx_tail + 1);
}

int16_t serial_read() {
  uint8_t tail = rx_tail;
  if (tail == rx_head) return -1;
  uint8_t byte = rx_ring[tail];
  rx_tail = (uint8_t)(tail + 1);
  return byte;
}

uint16_t serial_tx_free() {
  uint8_t used = (uint8_t)(tx_head - tx_tail);
  return (uint16_t)(SERIAL_TX_RING - 1 - used);
}

void serial_write(const uint8_t* p, uint8_t n) {
  uint8_t head = tx_head;
  while (n--) {
    tx_ring[head] = *p++;
    head = (uint8_t)(head + 1);
  }
  tx_head = head;
  UCSR0B |= _BV(UDRIE0);
}

uint16_t serial_rx_overruns() {
  uint16_t n;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { n = rx_lost; }
  return n;
}
