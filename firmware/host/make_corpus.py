#!/usr/bin/env python3
"""Write the libFuzzer seed corpus in corpus/ (checked in, small).

corpus/frame: the wire bytes of every golden vector, one file each, plus all of them in a row.
corpus/link:  operation scripts for fuzz_link.cpp (see its header): a handshake followed by
              each host command, time steps and a corrupted frame.
The files named by a SHA-1 are libFuzzer's own finds, merged in with
    build/fuzz_T -merge=1 corpus/T build/corpus-T
so every run starts from the coverage earlier runs reached.
"""
import json
import struct
from pathlib import Path

HERE = Path(__file__).resolve().parent
VECTORS = HERE.parent.parent / "protocol" / "vectors"


def frame_op(id_index: int, seq: int, payload: bytes, fix_hello: bool = False) -> bytes:
    return bytes((1 | (4 if fix_hello else 0), id_index, seq, len(payload))) + payload


def main() -> None:
    frame_dir = HERE / "corpus" / "frame"
    link_dir = HERE / "corpus" / "link"
    frame_dir.mkdir(parents=True, exist_ok=True)
    link_dir.mkdir(parents=True, exist_ok=True)
    all_wire = b""
    host_payloads = {}
    for f in sorted(VECTORS.glob("*.json")):
        for v in json.loads(f.read_text()):
            if "wire" not in v:
                continue
            wire = bytes.fromhex(v["wire"])
            all_wire += wire
            (frame_dir / v["name"]).write_bytes(wire)
            if v.get("valid") and v["id"] < 0x80:
                host_payloads.setdefault(v["id"], bytes.fromhex(v["payload"]))
    (frame_dir / "all_vectors").write_bytes(all_wire)

    hello = host_payloads[0x01]
    script = frame_op(0, 0, hello, fix_hello=True)
    seq = 1
    for msg_id in sorted(host_payloads):
        if msg_id == 0x01:
            continue
        script += frame_op(msg_id - 1, seq, host_payloads[msg_id]) + bytes((2, 5))
        seq += 1
    (link_dir / "session").write_bytes(script)
    # Deadman: drive, go silent past the timeout, drive again.
    drive = frame_op(1, 1, struct.pack("<Bhh", 0, 200, -200))
    (link_dir / "deadman").write_bytes(frame_op(0, 0, hello, True) + drive + bytes((2 | 4, 10)) + frame_op(1, 2, struct.pack("<Bh", 0, 50)))
    # Garbage, a latched STOP, refused actuation, then a new HELLO.
    (link_dir / "shutdown").write_bytes(
        bytes((0, 6, 1, 2, 3, 0, 9, 9)) + frame_op(0, 0, hello, True) + frame_op(2, 1, b"\x01")
        + frame_op(5, 2, host_payloads[0x06]) + frame_op(0, 3, hello, True) + frame_op(5, 4, host_payloads[0x06]))
    # Telemetry on, full transmit ring, sonar fault.
    tele = bytes((1, 0x00)) + struct.pack("<IHHHH", 0, 250, 10, 20, 30)
    (link_dir / "telemetry").write_bytes(
        frame_op(0, 0, bytes((1,)) + tele[2:6] + hello[5:7] + struct.pack("<HHH", 10, 20, 30), True)
        + bytes((2, 10, 3, 0x41, 2, 10, 3, 0xC2, 2, 50)))


if __name__ == "__main__":
    main()
