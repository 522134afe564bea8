// frame.h: COBS framing and CRC-16/MCRF4XX of the rovi link (protocol/PROTOCOL.md section 1).
// Pure code with no hardware access: the same file builds for the AVR and the host tests.
#pragma once
#include <stdint.h>
#include "protocol.h"

namespace rovi {

// CRC-16/MCRF4XX: poly 0x1021 reflected, init 0xFFFF, no final xor.
uint16_t crc16(const uint8_t* p, uint8_t n, uint16_t crc = 0xFFFF);

// COBS-encodes n bytes (n <= 254) into out (room for n + 1); returns the encoded length.
uint8_t cobs_encode(const uint8_t* in, uint8_t n, uint8_t* out);
// Decodes one COBS block in place; returns the decoded length or -1 when it is malformed.
int16_t cobs_decode(uint8_t* block, uint8_t n);

// Writes the wire frame (COBS block + 0x00) for a message into wire (room for MAX_WIRE_FRAME)
// and returns its length; 0 when the id is unknown or the payload does not fit its layout.
uint8_t frame_encode(uint8_t id, uint8_t seq, const uint8_t* payload, uint8_t len, uint8_t* wire);

enum FrameResult : uint8_t {
  FRAME_NONE = 0,     // no block ended with this byte (or it was empty)
  FRAME_OK,
  FRAME_OVERSIZE,     // more than MAX_WIRE_FRAME bytes before the delimiter
  FRAME_BAD_COBS,
  FRAME_BAD_LENGTH,   // decoded length out of bounds
  FRAME_UNKNOWN_ID,   // unknown id or wrong direction (id is set)
  FRAME_BAD_CRC,      // id is set
  FRAME_BAD_PAYLOAD,  // good CRC, payload does not fit the layout (id is set; counted as bad_length)
};

// Counters saturate at 0xFFFF (STATUS counters never wrap).
struct FrameStats {
  uint16_t frames;
  uint16_t oversize;
  uint16_t bad_cobs;
  uint16_t bad_length;
  uint16_t unknown_id;
  uint16_t bad_crc;
};

inline void saturating_inc(uint16_t& counter) {
  if (counter != 0xFFFF) counter++;
}

// Byte-at-a-time receiver. Checks in the order PROTOCOL.md gives: oversize, COBS, decoded
// length, id and direction, CRC with the id's CRC_EXTRA, payload length. Never acts on a bad
// block and is back in sync at the next delimiter.
class FrameDecoder {
 public:
  // accept_host: true on the MCU (host->MCU ids valid), false to read MCU frames.
  explicit FrameDecoder(bool accept_host) : accept_host_(accept_host), n_(0), overflow_(false) {
    memset(&stats, 0, sizeof(stats));
  }
  FrameResult feed(uint8_t byte);

  // The last good frame; valid until the next call of feed(). id is also set for rejected
  // blocks that got as far as the id check.
  uint8_t id;
  uint8_t seq;
  const uint8_t* payload;
  uint8_t len;
  FrameStats stats;

 private:
  FrameResult parse();
  bool accept_host_;
  uint8_t n_;
  bool overflow_;
  uint8_t buf_[MAX_WIRE_FRAME];
};

}  // namespace rovi
