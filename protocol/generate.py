#!/usr/bin/env python3
"""Generate the Python and C++ protocol tables from protocol/spec.yaml.

    python protocol/generate.py          # write daemon/rovi/link/messages.py, firmware/rovi/messages.h
    python protocol/generate.py --check  # exit 1 if either checked-in file is stale

Only the standard library and PyYAML are needed, so the firmware build can run it too.
"""

from __future__ import annotations

import argparse
import json
import sys
import zlib
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "protocol" / "spec.yaml"
PY_OUT = ROOT / "daemon" / "rovi" / "link" / "messages.py"
CPP_OUT = ROOT / "firmware" / "rovi" / "messages.h"

SCALARS = {  # wire type -> (struct code, size, C type)
    "u8": ("B", 1, "uint8_t"),
    "i8": ("b", 1, "int8_t"),
    "u16": ("H", 2, "uint16_t"),
    "i16": ("h", 2, "int16_t"),
    "u32": ("I", 4, "uint32_t"),
    "i32": ("i", 4, "int32_t"),
}
ENUM_SECTIONS = {  # spec section -> (class name, IntFlag?)
    "results": ("Result", False),
    "shutdown_reasons": ("ShutdownReason", False),
    "errors": ("ErrorCode", False),
    "sonar_status": ("SonarStatus", False),
    "motor_modes": ("MotorMode", False),
    "reset_causes": ("ResetCause", True),
    "status_flags": ("StatusFlag", True),
}


def crc16_mcrf4xx(data: bytes, crc: int = 0xFFFF) -> int:
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
    return crc


def strip_docs(node):
    if isinstance(node, dict):
        return {k: strip_docs(v) for k, v in node.items() if k != "doc"}
    if isinstance(node, list):
        return [strip_docs(v) for v in node]
    return node


def schema_hash(spec: dict) -> int:
    canonical = json.dumps(strip_docs(spec), sort_keys=True, separators=(",", ":"))
    return zlib.crc32(canonical.encode()) & 0xFFFFFFFF


def field_size(ftype: str) -> int:
    if ftype.startswith("char["):
        return int(ftype[5:-1])
    return SCALARS[ftype][1]


def struct_code(ftype: str) -> str:
    if ftype.startswith("char["):
        return f"{int(ftype[5:-1])}s"
    return SCALARS[ftype][0]


def crc_extra(name: str, msg: dict) -> int:
    """MAVLink-style CRC_EXTRA: one byte from the message's layout, fed into every frame's CRC."""
    if msg.get("frozen"):
        return 0
    parts = [name] + [f"{f['name']}:{f['type']}" for f in msg.get("fields", [])]
    if "list" in msg:
        lst = msg["list"]
        parts.append(f"{lst['name']}[{lst['max']}]")
        parts += [f"{f['name']}:{f['type']}" for f in lst["fields"]]
    crc = crc16_mcrf4xx(" ".join(parts).encode())
    return (crc & 0xFF) ^ (crc >> 8)


def camel(name: str) -> str:
    return "".join(p.capitalize() for p in name.lower().split("_"))


def singular(name: str) -> str:
    return name[:-1] if name.endswith("s") else name


class Message:
    def __init__(self, name: str, spec: dict):
        self.name = name
        self.spec = spec
        self.id = spec["id"]
        self.dir = spec["dir"]
        self.doc = spec.get("doc", "")
        self.fields = spec.get("fields", [])
        self.list = spec.get("list")
        self.actuation = bool(spec.get("actuation"))
        self.fixed_size = sum(field_size(f["type"]) for f in self.fields)
        self.item_size = sum(field_size(f["type"]) for f in self.list["fields"]) if self.list else 0
        self.max_items = self.list["max"] if self.list else 0
        self.crc_extra = crc_extra(name, spec)
        self.cls = camel(name)
        self.item_cls = (self.cls + camel(singular(self.list["name"]))) if self.list else None
        self.scalar_list = bool(self.list) and len(self.list["fields"]) == 1

    @property
    def max_size(self) -> int:
        return self.fixed_size + self.item_size * self.max_items


def load(path: Path = SPEC) -> dict:
    with open(path) as fh:
        spec = yaml.safe_load(fh)
    messages = [Message(n, m) for n, m in spec["messages"].items()]
    ids = [m.id for m in messages]
    if len(set(ids)) != len(ids):
        raise SystemExit(f"{path}: duplicate message ids")
    limit = spec["constants"]["MAX_PAYLOAD"]["value"]
    for m in messages:
        if m.max_size > limit:
            raise SystemExit(f"{path}: {m.name}: {m.max_size} bytes exceeds MAX_PAYLOAD {limit}")
        if (m.dir == "host") != (m.id < 0x80):
            raise SystemExit(f"{path}: {m.name}: host ids are < 0x80, mcu ids >= 0x80")
    return {"spec": spec, "messages": messages, "hash": schema_hash(spec)}


# ---------------------------------------------------------------- Python


def py_field_type(f: dict) -> str:
    return "str" if f["type"].startswith("char[") else "int"


def gen_python(model: dict) -> str:
    spec, messages, shash = model["spec"], model["messages"], model["hash"]
    out = [
        '"""Protocol tables generated from protocol/spec.yaml by protocol/generate.py. Do not edit."""',
        "",
        "from __future__ import annotations",
        "",
        "import enum",
        "import struct",
        "from dataclasses import dataclass",
        "from typing import ClassVar",
        "",
        f"PROTOCOL_VERSION = {spec['protocol_version']}",
        f"SCHEMA_HASH = 0x{shash:08X}",
        "",
    ]
    for name, c in spec["constants"].items():
        out.append(f"{name} = {c['value']}  # {c.get('doc', '')}")
    out.append("")
    for section, (cls, flag) in ENUM_SECTIONS.items():
        base = "enum.IntFlag" if flag else "enum.IntEnum"
        out += ["", f"class {cls}({base}):"]
        for name, e in spec[section].items():
            out.append(f"    {name} = {e['value']}")
        out += ["", f"{cls.upper()}_TEXT = {{"]
        for name, e in spec[section].items():
            out.append(f"    {e['value']}: {e['text']!r},")
        out.append("}")
        out.append("")
    out += ["", "class MsgId(enum.IntEnum):"]
    for m in messages:
        out.append(f"    {m.name} = 0x{m.id:02X}")
    out.append("")
    for m in messages:
        if m.list and not m.scalar_list:
            out += ["", "@dataclass(frozen=True, slots=True)", f"class {m.item_cls}:"]
            for f in m.list["fields"]:
                out.append(f"    {f['name']}: int")
            out.append("")
    for m in messages:
        fmt = "<" + "".join(struct_code(f["type"]) for f in m.fields)
        item_fmt = "<" + "".join(struct_code(f["type"]) for f in m.list["fields"]) if m.list else None
        out += ["", "@dataclass(frozen=True, slots=True)", f"class {m.cls}:", f'    """{m.doc}"""', ""]
        out += [
            f"    ID: ClassVar[int] = 0x{m.id:02X}",
            f"    NAME: ClassVar[str] = {m.name!r}",
            f"    DIR: ClassVar[str] = {m.dir!r}",
            f"    CRC_EXTRA: ClassVar[int] = 0x{m.crc_extra:02X}",
            f"    FIXED_SIZE: ClassVar[int] = {m.fixed_size}",
            f"    ITEM_SIZE: ClassVar[int] = {m.item_size}",
            f"    MAX_ITEMS: ClassVar[int] = {m.max_items}",
            f"    LIST_FIELD: ClassVar[str] = {(m.list['name'] if m.list else '')!r}",
            f"    _FMT: ClassVar[struct.Struct] = struct.Struct({fmt!r})",
        ]
        if m.list:
            out.append(f"    _ITEM_FMT: ClassVar[struct.Struct] = struct.Struct({item_fmt!r})")
        limits = {}
        for f in m.fields + (m.list["fields"] if m.list else []):
            if "min" in f or "max" in f:
                limits[f["name"]] = (f.get("min"), f.get("max"))
        out.append(f"    LIMITS: ClassVar[dict] = {limits!r}")
        out.append("")
        for f in m.fields:
            default = '""' if py_field_type(f) == "str" else "0"
            out.append(f"    {f['name']}: {py_field_type(f)} = {default}")
        if m.list:
            item_t = "int" if m.scalar_list else m.item_cls
            out.append(f"    {m.list['name']}: tuple[{item_t}, ...] = ()")
        # encode
        out += ["", "    def payload(self) -> bytes:"]
        args = []
        for f in m.fields:
            if f["type"].startswith("char["):
                args.append(f"self.{f['name']}.encode('ascii')")
            else:
                args.append(f"self.{f['name']}")
        out.append(f"        head = self._FMT.pack({', '.join(args)})")
        if m.list:
            lname = m.list["name"]
            if m.scalar_list:
                out.append(f"        body = b''.join(self._ITEM_FMT.pack(v) for v in self.{lname})")
            else:
                fields = ", ".join(f"v.{f['name']}" for f in m.list["fields"])
                out.append(f"        body = b''.join(self._ITEM_FMT.pack({fields}) for v in self.{lname})")
            out.append("        return head + body")
        else:
            out.append("        return head")
        # decode
        out += ["", "    @classmethod", f"    def decode(cls, payload: bytes) -> {m.cls!r}:"]
        out.append('        """Raise ValueError when the length does not fit the layout."""')
        if m.list:
            out += [
                "        extra = len(payload) - cls.FIXED_SIZE",
                "        if extra < 0 or extra % cls.ITEM_SIZE or extra // cls.ITEM_SIZE > cls.MAX_ITEMS:",
                f"            raise ValueError(f'{m.name}: bad payload length {{len(payload)}}')",
            ]
        else:
            out += [
                "        if len(payload) != cls.FIXED_SIZE:",
                f"            raise ValueError(f'{m.name}: bad payload length {{len(payload)}}')",
            ]
        if m.fields:
            out.append("        head = cls._FMT.unpack_from(payload, 0)")
        kwargs = []
        for i, f in enumerate(m.fields):
            if f["type"].startswith("char["):
                kwargs.append(f"{f['name']}=head[{i}].rstrip(b'\\0').decode('ascii', 'replace')")
            else:
                kwargs.append(f"{f['name']}=head[{i}]")
        if m.list:
            it = "cls._ITEM_FMT.iter_unpack(payload[cls.FIXED_SIZE:])"
            if m.scalar_list:
                kwargs.append(f"{m.list['name']}=tuple(v[0] for v in {it})")
            else:
                kwargs.append(f"{m.list['name']}=tuple({m.item_cls}(*v) for v in {it})")
        out.append(f"        return cls({', '.join(kwargs)})")
        out.append("")
    out += ["", "MESSAGES = {"]
    for m in messages:
        out.append(f"    0x{m.id:02X}: {m.cls},")
    out += ["}", ""]
    out.append("# Refused with SHUTDOWN while the firmware is in its shutdown state.")
    names = ", ".join(f"MsgId.{m.name}" for m in messages if m.actuation)
    out += [f"ACTUATION = frozenset({{{names}}})", ""]
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------- C++


def gen_cpp(model: dict) -> str:
    spec, messages, shash = model["spec"], model["messages"], model["hash"]
    out = [
        "// Protocol tables generated from protocol/spec.yaml by protocol/generate.py. Do not edit.",
        "// Host-buildable: only <stdint.h> and <string.h>; fields are read and written byte by byte,",
        "// little-endian, so the same code runs on the AVR and on the host.",
        "#pragma once",
        "#include <stdint.h>",
        "#include <string.h>",
        "",
        "namespace rovi {",
        "",
        f"constexpr uint8_t PROTOCOL_VERSION = {spec['protocol_version']};",
        f"constexpr uint32_t SCHEMA_HASH = 0x{shash:08X}UL;",
        "",
    ]
    for name, c in spec["constants"].items():
        v = c["value"]
        ctype = "uint32_t" if v > 0xFFFF else "uint16_t"
        suffix = "UL" if v > 0xFFFF else ""
        out.append(f"constexpr {ctype} {name} = {v}{suffix};  // {c.get('doc', '')}")
    out.append("")
    for section, (cls, _flag) in ENUM_SECTIONS.items():
        out.append(f"namespace {cls} {{")
        for name, e in spec[section].items():
            out.append(f"constexpr uint8_t {name} = {e['value']};  // {e['text']}")
        out.append(f"}}  // namespace {cls}")
        out.append("")
    out.append("namespace MsgId {")
    for m in messages:
        out.append(f"constexpr uint8_t {m.name} = 0x{m.id:02X};")
    out += ["}  // namespace MsgId", ""]
    out.append("// Refused with SHUTDOWN while the firmware is in its shutdown state.")
    test = " || ".join(f"id == MsgId::{m.name}" for m in messages if m.actuation)
    out += ["inline bool is_actuation(uint8_t id) {", f"  return {test};", "}", ""]
    out += [
        "inline uint16_t get_u16(const uint8_t* p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }",
        "inline uint32_t get_u32(const uint8_t* p) {",
        "  return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);",
        "}",
        "inline void put_u16(uint8_t* p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }",
        "inline void put_u32(uint8_t* p, uint32_t v) {",
        "  p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);",
        "}",
        "",
        "// Layout of one message id, for the frame parser's length check and CRC extra.",
        "struct MsgInfo {",
        "  uint8_t id;",
        "  uint8_t crc_extra;",
        "  uint8_t fixed_size;",
        "  uint8_t item_size;",
        "  uint8_t max_items;",
        "};",
        "",
        f"constexpr uint8_t MESSAGE_COUNT = {len(messages)};",
        "// Sorted by id; kept in RAM on the AVR (it is 5 bytes a message).",
        "static const MsgInfo MESSAGE_TABLE[MESSAGE_COUNT] = {",
    ]
    for m in sorted(messages, key=lambda m: m.id):
        out.append(
            f"  {{0x{m.id:02X}, 0x{m.crc_extra:02X}, {m.fixed_size}, {m.item_size}, {m.max_items}}},  // {m.name}"
        )
    out += [
        "};",
        "",
        "inline const MsgInfo* find_message(uint8_t id) {",
        "  for (uint8_t i = 0; i < MESSAGE_COUNT; i++) {",
        "    if (MESSAGE_TABLE[i].id == id) return &MESSAGE_TABLE[i];",
        "  }",
        "  return 0;",
        "}",
        "",
        "// True when len is a valid payload length for info.",
        "inline bool payload_fits(const MsgInfo* info, uint8_t len) {",
        "  if (len < info->fixed_size) return false;",
        "  uint8_t extra = len - info->fixed_size;",
        "  if (info->item_size == 0) return extra == 0;",
        "  return extra % info->item_size == 0 && extra / info->item_size <= info->max_items;",
        "}",
        "",
    ]

    def get_expr(ftype: str, off: str) -> str:
        size = field_size(ftype)
        ctype = SCALARS[ftype][2]
        if size == 1:
            return f"({ctype})p[{off}]"
        return f"({ctype})get_u{size * 8}(p + {off})"

    def put_stmt(ftype: str, off: str, val: str) -> str:
        size = field_size(ftype)
        if size == 1:
            return f"p[{off}] = (uint8_t){val};"
        return f"put_u{size * 8}(p + {off}, (uint{size * 8}_t){val});"

    for m in messages:
        out.append(f"// {m.name} (0x{m.id:02X}, {m.dir}): {m.doc}")
        if m.list:
            out.append(f"struct {m.item_cls} {{")
            for f in m.list["fields"]:
                out.append(f"  {SCALARS[f['type']][2]} {f['name']};")
            out.append("};")
        out.append(f"struct {m.cls} {{")
        out += [
            f"  static constexpr uint8_t ID = 0x{m.id:02X};",
            f"  static constexpr uint8_t CRC_EXTRA = 0x{m.crc_extra:02X};",
            f"  static constexpr uint8_t FIXED_SIZE = {m.fixed_size};",
            f"  static constexpr uint8_t ITEM_SIZE = {m.item_size};",
            f"  static constexpr uint8_t MAX_ITEMS = {m.max_items};",
            f"  static constexpr uint8_t MAX_SIZE = {m.max_size};",
        ]
        for f in m.fields + (m.list["fields"] if m.list else []):
            for bound in ("min", "max"):
                if bound in f:
                    out.append(f"  static constexpr int32_t {f['name'].upper()}_{bound.upper()} = {f[bound]};")
        for f in m.fields:
            if f["type"].startswith("char["):
                out.append(f"  char {f['name']}[{field_size(f['type'])}];")
            else:
                out.append(f"  {SCALARS[f['type']][2]} {f['name']};")
        if m.list:
            out.append(f"  uint8_t {m.list['name']}_count;")
            out.append(f"  {m.item_cls} {m.list['name']}[{m.max_items}];")
        # decode
        out.append("  // Returns false when len does not fit the layout.")
        out.append("  bool decode(const uint8_t* p, uint8_t len) {")
        if m.list:
            out.append("    if (len < FIXED_SIZE || (len - FIXED_SIZE) % ITEM_SIZE) return false;")
            out.append("    if ((len - FIXED_SIZE) / ITEM_SIZE > MAX_ITEMS) return false;")
        else:
            out.append("    if (len != FIXED_SIZE) return false;")
        off = 0
        for f in m.fields:
            if f["type"].startswith("char["):
                out.append(f"    memcpy({f['name']}, p + {off}, {field_size(f['type'])});")
            else:
                out.append(f"    {f['name']} = {get_expr(f['type'], str(off))};")
            off += field_size(f["type"])
        if m.list:
            ln = m.list["name"]
            out.append(f"    {ln}_count = (len - FIXED_SIZE) / ITEM_SIZE;")
            out.append(f"    for (uint8_t i = 0; i < {ln}_count; i++) {{")
            out.append("      const uint8_t* q = p + FIXED_SIZE + i * ITEM_SIZE;")
            ioff = 0
            for f in m.list["fields"]:
                expr = get_expr(f["type"], str(ioff)).replace("p[", "q[").replace("(p +", "(q +")
                out.append(f"      {ln}[i].{f['name']} = {expr};")
                ioff += field_size(f["type"])
            out.append("    }")
        out.append("    (void)p;")
        out.append("    return true;")
        out.append("  }")
        # encode
        out.append("  // Writes the payload to p (room for MAX_SIZE) and returns its length.")
        out.append("  uint8_t encode(uint8_t* p) const {")
        off = 0
        for f in m.fields:
            if f["type"].startswith("char["):
                out.append(f"    memcpy(p + {off}, {f['name']}, {field_size(f['type'])});")
            else:
                out.append(f"    {put_stmt(f['type'], str(off), f['name'])}")
            off += field_size(f["type"])
        if m.list:
            ln = m.list["name"]
            out.append(f"    for (uint8_t i = 0; i < {ln}_count; i++) {{")
            out.append("      uint8_t* q = p + FIXED_SIZE + i * ITEM_SIZE;")
            ioff = 0
            for f in m.list["fields"]:
                stmt = put_stmt(f["type"], str(ioff), f"{ln}[i].{f['name']}")
                stmt = stmt.replace("p[", "q[").replace("(p +", "(q +")
                out.append(f"      {stmt}")
                ioff += field_size(f["type"])
            out.append("    }")
            out.append(f"    return FIXED_SIZE + {ln}_count * ITEM_SIZE;")
        else:
            out.append("    (void)p;")
            out.append("    return FIXED_SIZE;")
        out.append("  }")
        out.append("};")
        out.append("")
    out.append("}  // namespace rovi")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if the checked-in outputs are stale")
    args = parser.parse_args(argv)
    model = load()
    outputs = {PY_OUT: gen_python(model), CPP_OUT: gen_cpp(model)}
    stale = [p for p, text in outputs.items() if not p.exists() or p.read_text() != text]
    if args.check:
        for p in stale:
            print(f"{p.relative_to(ROOT)} is stale: run python protocol/generate.py", file=sys.stderr)
        return 1 if stale else 0
    for p in stale:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(outputs[p])
        print(f"wrote {p.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
