"""Frames on the wire: COBS(id, seq, payload, crc16) followed by a 0x00 delimiter.

The CRC is CRC-16/MCRF4XX over id, seq, payload and the message's CRC_EXTRA byte (which is
not sent), so a peer built from a different spec rejects the frame instead of misreading it.
The decoder never raises: every bad frame is counted by kind and dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rovi.link import messages as m

DELIMITER = 0x00
OVERHEAD = 6  # id + seq + crc16 + COBS code byte + delimiter


def crc16_mcrf4xx(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX ("X.25" without the final xor): poly 0x1021 reflected, init 0xFFFF."""
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
    return crc


def _make_table() -> list[int]:
    return [crc16_mcrf4xx(bytes([i]), 0) for i in range(256)]


_TABLE = _make_table()


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """Table-driven CRC-16/MCRF4XX, same result as crc16_mcrf4xx."""
    table = _TABLE
    for byte in data:
        crc = (crc >> 8) ^ table[(crc ^ byte) & 0xFF]
    return crc


def cobs_encode(data: bytes) -> bytes:
    out = bytearray()
    code_pos = 0
    out.append(0)
    code = 1
    for byte in data:
        if byte:
            out.append(byte)
            code += 1
        if not byte or code == 0xFF:
            out[code_pos] = code
            code_pos = len(out)
            out.append(0)
            code = 1
    out[code_pos] = code
    return bytes(out)


def cobs_decode(data: bytes) -> bytes | None:
    """Decode one COBS block (without its delimiter); None when it is malformed."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            return None
        end = i + code
        if end > n:
            return None
        chunk = data[i + 1 : end]
        if 0 in chunk:
            return None
        out += chunk
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def encode_frame(msg, seq: int, payload: bytes | None = None) -> bytes:
    """Wire bytes for one message: COBS block + delimiter (``payload`` if already encoded)."""
    body = bytes((msg.ID, seq & 0xFF)) + (msg.payload() if payload is None else payload)
    crc = crc16(body + bytes((msg.CRC_EXTRA,)))
    return cobs_encode(body + bytes((crc & 0xFF, crc >> 8))) + b"\x00"


@dataclass(slots=True)
class Frame:
    seq: int
    msg: object


@dataclass
class DecoderStats:
    frames: int = 0
    bad_cobs: int = 0
    bad_crc: int = 0
    bad_length: int = 0
    unknown_id: int = 0
    oversize: int = 0
    by_kind: dict = field(default_factory=dict)

    @property
    def errors(self) -> int:
        return self.bad_cobs + self.bad_crc + self.bad_length + self.unknown_id + self.oversize


class FrameDecoder:
    """Feed it any bytes; get back the valid frames. Resyncs at the next delimiter after garbage.

    ``accept`` limits which direction's messages are valid (``"host"`` or ``"mcu"``); frames of
    the other direction count as unknown ids.
    """

    def __init__(self, accept: str | None = None):
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._overflow = False
        self._accept = accept
        self.last_rejected_id = 0  # id of the last frame dropped as unknown or of bad length

    def feed(self, data: bytes) -> list[Frame]:
        frames: list[Frame] = []
        for byte in data:
            if byte != DELIMITER:
                if len(self._buf) < m.MAX_WIRE_FRAME:
                    self._buf.append(byte)
                else:
                    self._overflow = True
                continue
            if self._overflow:
                self.stats.oversize += 1
            elif self._buf:
                frame = self._parse(bytes(self._buf))
                if frame is not None:
                    frames.append(frame)
            self._buf.clear()
            self._overflow = False
        return frames

    def _parse(self, block: bytes) -> Frame | None:
        raw = cobs_decode(block)
        if raw is None:
            self.stats.bad_cobs += 1
            return None
        if len(raw) < 4 or len(raw) > m.MAX_FRAME:
            self.stats.bad_length += 1
            return None
        cls = m.MESSAGES.get(raw[0])
        if cls is None or (self._accept is not None and cls.DIR != self._accept):
            self.last_rejected_id = raw[0]
            self.stats.unknown_id += 1
            return None
        crc = crc16(raw[:-2] + bytes((cls.CRC_EXTRA,)))
        if crc != raw[-2] | (raw[-1] << 8):
            self.stats.bad_crc += 1
            return None
        try:
            msg = cls.decode(raw[2:-2])
        except ValueError:
            self.last_rejected_id = raw[0]
            self.stats.bad_length += 1
            return None
        self.stats.frames += 1
        self.stats.by_kind[cls.NAME] = self.stats.by_kind.get(cls.NAME, 0) + 1
        return Frame(seq=raw[1], msg=msg)
