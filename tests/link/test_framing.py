"""Framing: CRC and COBS against independent oracles, golden vectors, and the decoder's promises."""

import json
from pathlib import Path

import pytest
from cobs import cobs as cobs_oracle
from crc import Calculator, Configuration
from hypothesis import given, settings
from hypothesis import strategies as st

from rovi.link import framing
from rovi.link import messages as m

VECTORS = Path(__file__).resolve().parents[2] / "protocol" / "vectors"
MCRF4XX = Calculator(Configuration(width=16, polynomial=0x1021, init_value=0xFFFF, final_xor_value=0,
                                   reverse_input=True, reverse_output=True))


def load(name):
    return json.loads((VECTORS / name).read_text())


def test_crc_check_value():
    assert framing.crc16(b"123456789") == 0x6F91
    assert framing.crc16_mcrf4xx(b"123456789") == 0x6F91
    for v in load("crc.json"):
        assert framing.crc16(bytes.fromhex(v["data"])) == v["crc16"]


@given(st.binary(max_size=300))
def test_crc_matches_oracle(data):
    assert framing.crc16(data) == MCRF4XX.checksum(data) == framing.crc16_mcrf4xx(data)


@given(st.binary(max_size=700))
def test_cobs_matches_oracle(data):
    encoded = framing.cobs_encode(data)
    assert encoded == cobs_oracle.encode(data)
    assert 0 not in encoded
    assert framing.cobs_decode(encoded) == data


@pytest.mark.parametrize("vector", load("messages.json"), ids=lambda v: v["name"])
def test_golden_valid_vectors(vector):
    cls = m.MESSAGES[vector["id"]]
    msg = cls.decode(bytes.fromhex(vector["payload"]))
    assert framing.encode_frame(msg, vector["seq"]).hex() == vector["wire"]
    frames = framing.FrameDecoder(accept=cls.DIR).feed(bytes.fromhex(vector["wire"]))
    assert len(frames) == 1
    assert frames[0].seq == vector["seq"] and frames[0].msg == msg
    assert msg.NAME == vector["message"]


REASON_COUNTERS = {"bad_crc": ("bad_crc",), "oversize": ("oversize",),
                   "bad_frame": ("bad_cobs", "bad_length", "unknown_id")}


@pytest.mark.parametrize("vector", load("malformed.json"), ids=lambda v: v["name"])
def test_golden_malformed_vectors_are_counted_and_dropped(vector):
    decoder = framing.FrameDecoder(accept="host")
    assert decoder.feed(bytes.fromhex(vector["wire"])) == []
    counted = {k: getattr(decoder.stats, k) for ks in REASON_COUNTERS.values() for k in ks}
    assert sum(counted.values()) == 1
    assert any(counted[k] == 1 for k in REASON_COUNTERS[vector["reason"]]), counted
    # and the decoder is in sync for the next good frame
    good = framing.encode_frame(m.Ping(nonce=7), 1)
    assert [f.msg for f in decoder.feed(good)] == [m.Ping(nonce=7)]


def test_overhead_is_six_bytes_for_every_message():
    for cls in m.MESSAGES.values():
        msg = _largest(cls)
        wire = framing.encode_frame(msg, 0x42)
        assert len(wire) - len(msg.payload()) <= framing.OVERHEAD == 6
        assert len(wire) <= m.MAX_WIRE_FRAME


def _largest(cls):
    import dataclasses

    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name == cls.LIST_FIELD:
            item = {"values": 1, "wheels": m.EncodersWheel(1, 1), "pixels": m.SetRgbPixel(1, 2, 3, 4),
                    "servos": m.SetServosServo(1, 1500, 10)}[f.name]
            kwargs[f.name] = (item,) * cls.MAX_ITEMS
    return cls(**kwargs)


# --------------------------------------------------------------- property tests

INT_RANGES = {"u8": (0, 255), "i8": (-128, 127), "u16": (0, 65535), "i16": (-32768, 32767),
              "u32": (0, 2**32 - 1), "i32": (-(2**31), 2**31 - 1)}
CODES = {"B": "u8", "b": "i8", "H": "u16", "h": "i16", "I": "u32", "i": "i32"}


def _field_strategies(fmt: str):
    out = []
    for code in fmt.lstrip("<").replace("12s", "S"):
        if code == "S":
            out.append(st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789-", max_size=12))
        else:
            out.append(st.integers(*INT_RANGES[CODES[code]]))
    return out


def message_strategy(cls):
    import dataclasses

    fields = [f for f in dataclasses.fields(cls)]
    head = [f.name for f in fields if f.name != cls.LIST_FIELD]
    heads = _field_strategies(cls._FMT.format)
    kwargs = dict(zip(head, heads))
    list_fields = [cls.LIST_FIELD] if cls.LIST_FIELD else []
    if list_fields:
        item_strats = _field_strategies(cls._ITEM_FMT.format)
        item_cls = {"values": None, "wheels": m.EncodersWheel, "pixels": m.SetRgbPixel,
                    "servos": m.SetServosServo}[list_fields[0]]
        item = item_strats[0] if item_cls is None else st.builds(item_cls, *item_strats)
        kwargs[list_fields[0]] = st.lists(item, max_size=cls.MAX_ITEMS).map(tuple)
    return st.builds(cls, **kwargs)


ANY_MESSAGE = st.one_of([message_strategy(cls) for cls in m.MESSAGES.values()])


@settings(max_examples=400)
@given(ANY_MESSAGE, st.integers(0, 255))
def test_round_trip_every_message(msg, seq):
    frames = framing.FrameDecoder().feed(framing.encode_frame(msg, seq))
    assert len(frames) == 1 and frames[0].msg == msg and frames[0].seq == seq


@settings(max_examples=400)
@given(st.binary(max_size=400))
def test_garbage_never_raises(data):
    decoder = framing.FrameDecoder()
    decoder.feed(data)
    decoder.feed(data[: len(data) // 2])


@settings(max_examples=300)
@given(st.binary(max_size=200), ANY_MESSAGE, st.integers(0, 255))
def test_resync_within_one_frame_after_garbage(garbage, msg, seq):
    decoder = framing.FrameDecoder()
    wire = framing.encode_frame(msg, seq)
    frames = decoder.feed(garbage + b"\x00" + wire)
    assert frames and frames[-1].msg == msg


@settings(max_examples=300)
@given(ANY_MESSAGE, st.integers(0, 255), st.data())
def test_truncated_or_flipped_frames_are_never_acted_on(msg, seq, data):
    wire = bytearray(framing.encode_frame(msg, seq))
    cut = data.draw(st.integers(0, len(wire) - 2))
    decoder = framing.FrameDecoder()
    assert decoder.feed(bytes(wire[:cut]) + b"\x00") == []
    pos = data.draw(st.integers(0, len(wire) - 2))
    bit = data.draw(st.integers(0, 7))
    wire[pos] ^= 1 << bit
    # CRC-16 catches every single-bit error; a flip that makes a 0x00 splits the frame in two
    # halves that both fail their checks.
    assert decoder.feed(bytes(wire)) == []
