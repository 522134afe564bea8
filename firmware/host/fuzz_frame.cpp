// fuzz_frame.cpp: libFuzzer target for the frame parser. Any bytes, both directions: the
// decoder must never crash, never read out of bounds (ASan), and every frame it accepts must
// encode back to a frame that decodes to the same id, seq and payload.
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include "frame.h"

using namespace rovi;

static void check_frame(const FrameDecoder& d, bool accept_host) {
  if (d.len > MAX_PAYLOAD) abort();
  uint8_t id = d.id, seq = d.seq, len = d.len;
  uint8_t payload[MAX_PAYLOAD];
  memcpy(payload, d.payload, len);
  uint8_t wire[MAX_WIRE_FRAME];
  uint8_t n = frame_encode(id, seq, payload, len, wire);
  if (n == 0 || n > MAX_WIRE_FRAME || wire[n - 1] != 0) abort();
  FrameDecoder again(accept_host);
  FrameResult r = FRAME_NONE;
  for (uint8_t i = 0; i < n; i++) {
    r = again.feed(wire[i]);
    if (i + 1 < n && r != FRAME_NONE) abort();
  }
  if (r != FRAME_OK || again.id != id || again.seq != seq || again.len != len) abort();
  if (memcmp(again.payload, payload, len) != 0) abort();
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  FrameDecoder to_mcu(true), to_host(false);
  for (size_t i = 0; i < size; i++) {
    if (to_mcu.feed(data[i]) == FRAME_OK) check_frame(to_mcu, true);
    if (to_host.feed(data[i]) == FRAME_OK) check_frame(to_host, false);
  }
  uint8_t copy[255];
  uint8_t n = size > 254 ? 254 : (uint8_t)size;
  memcpy(copy, data, n);
  uint8_t enc[256];
  uint8_t m = cobs_encode(copy, n, enc);
  if (memchr(enc, 0, m) != nullptr && n <= 253) abort();
  return 0;
}
