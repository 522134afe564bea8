// fuzz_link.cpp: libFuzzer target for the link session (frame parser + dispatch + deadman +
// telemetry) on fake hardware. The input is a script of operations, so the fuzzer reaches
// frames with good CRCs and real sessions instead of only garbage:
//   op&3 == 0  raw bytes:   n (mod 32), n bytes to the receive ring
//   op&3 == 1  a frame:     id index (mod 10), seq, length (mod MAX_PAYLOAD+1), payload; the CRC
//                           is always good; with op&4 a HELLO gets the right version and hash
//   op&3 == 2  time:        advance the clock by b*4 ms (b*64 with op&4)
//   op&3 == 3  environment: transmit ring room, sonar status, receive overruns
// One link_poll() after each operation. Invariants (abort on violation): every byte the MCU
// sends is part of a good frame; in shutdown the motors are at 0; past the link timeout
// without a good frame the motors are at 0.
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include "fake_hal.h"
#include "frame.h"
#include "hal.h"
#include "link.h"

using namespace rovi;

// Not frame_encode(): that refuses payloads whose length does not fit the message, and the
// fuzzer wants good-CRC frames of any length to reach the link's BAD_LENGTH path.
static void push_frame(uint8_t id, uint8_t seq, const uint8_t* p, uint8_t len) {
  const MsgInfo* info = find_message(id);
  uint8_t raw[MAX_PAYLOAD + 4], wire[MAX_WIRE_FRAME];
  raw[0] = id;
  raw[1] = seq;
  memcpy(raw + 2, p, len);
  uint16_t crc = crc16(raw, len + 2);
  crc = crc16(&info->crc_extra, 1, crc);
  raw[len + 2] = (uint8_t)crc;
  raw[len + 3] = (uint8_t)(crc >> 8);
  uint8_t n = cobs_encode(raw, len + 4, wire);
  wire[n++] = 0;
  hal.rx.insert(hal.rx.end(), wire, wire + n);
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  hal.reset();
  hal.now_ms = 5;
  link_init(size ? data[0] & 0x1F : 0, true);
  FrameDecoder out(false);
  size_t i = size ? 1 : 0;
  while (i < size) {
    uint8_t op = data[i++];
    auto next = [&]() -> uint8_t { return i < size ? data[i++] : 0; };
    switch (op & 3) {
      case 0: {
        uint8_t n = next() % 32;
        for (uint8_t k = 0; k < n && i < size; k++) hal.rx.push_back(data[i++]);
        break;
      }
      case 1: {
        uint8_t id = (uint8_t)(1 + next() % 10);
        uint8_t seq = next();
        uint8_t len = next() % (MAX_PAYLOAD + 1);
        uint8_t p[MAX_PAYLOAD];
        for (uint8_t k = 0; k < len; k++) p[k] = next();
        if (id == MsgId::HELLO && len == Hello::FIXED_SIZE && (op & 4)) {
          p[0] = PROTOCOL_VERSION;
          put_u32(p + 1, SCHEMA_HASH);
        }
        push_frame(id, seq, p, len);
        break;
      }
      case 2:
        hal.now_ms += (uint32_t)next() * ((op & 4) ? 64 : 4);
        break;
      default: {
        uint8_t b = next();
        hal.tx_capacity = (uint16_t)(64 + b % 192);
        hal.sonar_status = b % 4;
        hal.rx_overruns = (uint16_t)(hal.rx_overruns + (b >> 6));
        break;
      }
    }
    link_poll();
    link_loop_time(op);
    for (uint8_t b : hal.tx) {
      FrameResult r = out.feed(b);
      if (r != FRAME_NONE && r != FRAME_OK) abort();
    }
    hal.tx.clear();
    const LinkState& st = link_state();
    if (st.shutdown != ShutdownReason::NONE && motors_active()) abort();
    if (st.session && hal.now_ms - st.last_rx_ms >= st.link_timeout_ms && motors_active()) abort();
  }
  return 0;
}
