#!/usr/bin/env python3
"""Write the golden vectors protocol/vectors/*.json from fixed example messages.

Run after a spec change (the vectors change with the schema): the Python tests check the
framing code still produces exactly these bytes, and the firmware's host tests check the C++
side agrees with them byte for byte. Each vector: name, wire (hex incl. the 0x00 delimiter),
valid, and either id/seq/payload/message/fields or the reason it must be rejected.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "daemon"))

from rovi.link import framing  # noqa: E402
from rovi.link import messages as m  # noqa: E402

OUT = ROOT / "protocol" / "vectors"

EXAMPLES = [
    (1, m.Hello(protocol_version=m.PROTOCOL_VERSION, schema_hash=m.SCHEMA_HASH, link_timeout_ms=250,
                encoder_period_ms=20, sonar_period_ms=50, status_period_ms=500)),
    (2, m.SetMotors(mode=m.MotorMode.PWM, values=(255, -255, 0, 17))),
    (3, m.SetMotors(mode=m.MotorMode.TICKS, values=(1200, -1200))),
    (4, m.SetMotors(mode=m.MotorMode.PWM, values=())),
    (5, m.Stop(latch=0)),
    (6, m.Stop(latch=1)),
    (7, m.SetPid(kp_milli=800, ki_milli=150, kd_milli=5, period_ms=20)),
    (8, m.ResetEncoders(mask=0x0F)),
    (9, m.Buzzer(freq_hz=1900, on_ms=200, off_ms=10, repeat=1)),
    (10, m.SetRgb(pixels=(m.SetRgbPixel(0, 255, 0, 0), m.SetRgbPixel(1, 0, 0, 0)))),
    (11, m.SetServos(servos=tuple(m.SetServosServo(i, 500 + 250 * i, 100 * i) for i in range(8)))),
    (12, m.SonarRgb(mode=1, r1=255, g1=0, b1=0, r2=0, g2=0, b2=255,
                    cycle_r1=20, cycle_g1=0, cycle_b1=0, cycle_r2=0, cycle_g2=0, cycle_b2=20)),
    (13, m.Ping(nonce=0xDEADBEEF)),
    (0, m.Identify(protocol_version=m.PROTOCOL_VERSION, schema_hash=m.SCHEMA_HASH, fw_major=0, fw_minor=1,
                   fw_patch=0, board="mega2560", motors=4, encoders=4, servos=8, rgb=1, sonar=1,
                   rx_buffer=m.RX_BUFFER, reset_cause=m.ResetCause.EXTERNAL, shutdown_reason=m.ShutdownReason.BOOT)),
    (14, m.Ack(cmd_seq=13, result=m.Result.OK)),
    (14, m.Ack(cmd_seq=200, result=m.Result.OUT_OF_ORDER)),
    (14, m.Encoders(t_us=123456789, wheels=tuple(m.EncodersWheel(c, s) for c, s in
                                                 ((1000, 250), (-1000, -250), (0, 0), (2**31 - 1, -32768))))),
    (14, m.Sonar(t_ms=5000, mm=1234, status=m.SonarStatus.OK)),
    (14, m.Status(uptime_ms=60000, bad_crc=1, bad_frame=2, rx_overruns=0, dropped=3, deadman_trips=4,
                  shutdown_reason=m.ShutdownReason.NONE, flags=0b110, loop_max_us=812)),
    (14, m.Pong(nonce=0xDEADBEEF, t_us=42)),
    (14, m.Error(code=m.ErrorCode.SONAR_FAULT, detail=7)),
    (255, m.Ping(nonce=0)),  # zero bytes everywhere: COBS must still work
]


def fields_of(msg) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(msg)))


def valid_vector(seq: int, msg) -> dict:
    wire = framing.encode_frame(msg, seq)
    return {
        "name": f"{msg.NAME.lower()}_seq{seq}",
        "valid": True,
        "message": msg.NAME,
        "id": msg.ID,
        "seq": seq,
        "payload": msg.payload().hex(),
        "wire": wire.hex(),
        "fields": fields_of(msg),
    }


def raw_frame(body: bytes, extra: int) -> bytes:
    crc = framing.crc16(body + bytes((extra,)))
    return framing.cobs_encode(body + bytes((crc & 0xFF, crc >> 8))) + b"\x00"


def malformed_vectors() -> list[dict]:
    good = framing.encode_frame(m.SetMotors(mode=0, values=(100, -100)), 9)
    raw = framing.cobs_decode(good[:-1])
    flipped = bytearray(raw)
    flipped[3] ^= 0x01
    cases = [
        ("bad_crc_flipped_bit", framing.cobs_encode(bytes(flipped)) + b"\x00", "bad_crc"),
        ("bad_crc_wrong_extra", raw_frame(raw[:-2], 0x00), "bad_crc"),
        ("unknown_id", raw_frame(bytes((0x55, 1)), 0), "bad_frame"),
        ("too_short", framing.cobs_encode(b"\x02\x01\x00") + b"\x00", "bad_frame"),
        ("bad_length_set_motors_odd", raw_frame(bytes((0x02, 1, 0, 1)), m.SetMotors.CRC_EXTRA), "bad_frame"),
        ("bad_length_ping_short", raw_frame(bytes((0x0A, 1, 1, 2, 3)), m.Ping.CRC_EXTRA), "bad_frame"),
        ("too_many_items", raw_frame(bytes((0x02, 1, 0)) + b"\x01\x00" * 5, m.SetMotors.CRC_EXTRA), "bad_frame"),
        ("bad_cobs_code_past_end", bytes((0x09, 0x02, 0x01)) + b"\x00", "bad_frame"),
        ("oversize", b"\x01" * (m.MAX_WIRE_FRAME + 1) + b"\x00", "oversize"),
        ("mcu_id_sent_to_mcu", framing.encode_frame(m.Pong(nonce=1, t_us=2), 3), "bad_frame"),
    ]
    return [{"name": n, "valid": False, "reason": r, "wire": w.hex(), "to": "mcu"} for n, w, r in cases]


def main(out: Path = OUT) -> int:
    out.mkdir(parents=True, exist_ok=True)
    vectors = [valid_vector(seq, msg) for seq, msg in EXAMPLES]
    for v in vectors:
        v["to"] = "mcu" if m.MESSAGES[v["id"]].DIR == "host" else "host"
    files = {
        "messages.json": vectors,
        "malformed.json": malformed_vectors(),
        "crc.json": [{"name": "check_123456789", "data": b"123456789".hex(), "crc16": 0x6F91}],
    }
    for name, data in files.items():
        (out / name).write_text(json.dumps(data, indent=1) + "\n")
        print(f"wrote {out / name} ({len(data)} vectors)")
    return 0


if __name__ == "__main__":
    # an optional folder instead of protocol/vectors: the staleness test writes a fresh set there
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT))
