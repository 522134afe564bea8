// frame.cpp: COBS + CRC-16/MCRF4XX framing, byte for byte the same as daemon/rovi/link/framing.py.
#include "frame.h"

namespace rovi {

uint16_t crc16(const uint8_t* p, uint8_t n, uint16_t crc) {
  // The byte-at-a-time form of the reflected 0x1021 CRC (avr-libc's _crc_ccitt_update written
  // in C): no table in RAM or flash and a few shifts per byte instead of eight iterations.
  while (n--) {
    uint8_t d = (uint8_t)(*p++ ^ (uint8_t)crc);
    d = (uint8_t)(d ^ (uint8_t)(d << 4));
    crc = (uint16_t)((((uint16_t)d << 8) | (crc >> 8)) ^ (uint8_t)(d >> 4) ^ ((uint16_t)d << 3));
  }
  return crc;
}

uint8_t cobs_encode(const uint8_t* in, uint8_t n, uint8_t* out) {
  uint8_t code_pos = 0;
  uint8_t o = 1;
  uint8_t code = 1;
  for (uint8_t i = 0; i < n; i++) {
    if (in[i]) {
      out[o++] = in[i];
      code++;
    }
    if (!in[i] || code == 0xFF) {
      out[code_pos] = code;
      code_pos = o++;
      code = 1;
    }
  }
  out[code_pos] = code;
  return o;
}

int16_t cobs_decode(uint8_t* block, uint8_t n) {
  // In place: the write index never passes the read index.
  uint8_t i = 0, o = 0;
  while (i < n) {
    uint8_t code = block[i];
    if (code == 0) return -1;
    uint16_t end = (uint16_t)i + code;
    if (end > n) return -1;
    for (uint8_t k = i + 1; k < end; k++) {
      if (block[k] == 0) return -1;
      block[o++] = block[k];
    }
    i = (uint8_t)end;
    if (code != 0xFF && i < n) block[o++] = 0;
  }
  return o;
}

uint8_t frame_encode(uint8_t id, uint8_t seq, const uint8_t* payload, uint8_t len, uint8_t* wire) {
  const MsgInfo* info = find_message(id);
  if (!info || len > MAX_PAYLOAD || !payload_fits(info, len)) return 0;
  uint8_t raw[MAX_FRAME];
  raw[0] = id;
  raw[1] = seq;
  memcpy(raw + 2, payload, len);
  uint16_t crc = crc16(raw, len + 2);
  crc = crc16(&info->crc_extra, 1, crc);
  raw[len + 2] = (uint8_t)crc;
  raw[len + 3] = (uint8_t)(crc >> 8);
  uint8_t n = cobs_encode(raw, len + 4, wire);
  wire[n] = 0;
  return n + 1;
}

FrameResult FrameDecoder::feed(uint8_t byte) {
  if (byte != 0) {
    if (n_ < MAX_WIRE_FRAME) {
      buf_[n_++] = byte;
    } else {
      overflow_ = true;
    }
    return FRAME_NONE;
  }
  FrameResult r = FRAME_NONE;
  if (overflow_) {
    saturating_inc(stats.oversize);
    r = FRAME_OVERSIZE;
  } else if (n_) {
    r = parse();
  }
  n_ = 0;
  overflow_ = false;
  return r;
}

FrameResult FrameDecoder::parse() {
  int16_t n = cobs_decode(buf_, n_);
  if (n < 0) {
    saturating_inc(stats.bad_cobs);
    return FRAME_BAD_COBS;
  }
  if (n < 4 || n > (int16_t)MAX_FRAME) {
    saturating_inc(stats.bad_length);
    return FRAME_BAD_LENGTH;
  }
  id = buf_[0];
  const MsgInfo* info = find_message(id);
  bool host_id = id < 0x80;
  if (!info || host_id != accept_host_) {
    saturating_inc(stats.unknown_id);
    return FRAME_UNKNOWN_ID;
  }
  uint16_t crc = crc16(buf_, (uint8_t)(n - 2));
  crc = crc16(&info->crc_extra, 1, crc);
  if (crc != (uint16_t)(buf_[n - 2] | (buf_[n - 1] << 8))) {
    saturating_inc(stats.bad_crc);
    return FRAME_BAD_CRC;
  }
  uint8_t plen = (uint8_t)(n - 4);
  if (!payload_fits(info, plen)) {
    saturating_inc(stats.bad_length);
    return FRAME_BAD_PAYLOAD;
  }
  saturating_inc(stats.frames);
  seq = buf_[1];
  payload = buf_ + 2;
  len = plen;
  return FRAME_OK;
}

}  // namespace rovi
