"""The protocol's single source of truth: generated tables are fresh and agree with the spec."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import yaml

from rovi.link import messages as m

ROOT = Path(__file__).resolve().parents[2]


def test_generated_files_are_not_stale():
    result = subprocess.run([sys.executable, "protocol/generate.py", "--check"], cwd=ROOT,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr


def test_golden_vectors_are_not_stale(tmp_path):
    """make_vectors.py reproduces the checked-in vectors (they change with the schema)."""
    before = {p.name: p.read_text() for p in (ROOT / "protocol" / "vectors").glob("*.json")}
    subprocess.run([sys.executable, str(ROOT / "protocol" / "make_vectors.py"), str(tmp_path)], check=True,
                   capture_output=True, timeout=60)
    after = {p.name: p.read_text() for p in tmp_path.glob("*.json")}
    assert before and after == before


def test_schema_hash_is_in_both_outputs():
    header = (ROOT / "firmware" / "rovi" / "messages.h").read_text()
    assert f"SCHEMA_HASH = 0x{m.SCHEMA_HASH:08X}UL" in header


def test_constants_and_codes_have_the_same_names_on_both_sides():
    spec = yaml.safe_load((ROOT / "protocol" / "spec.yaml").read_text())
    header = (ROOT / "firmware" / "rovi" / "messages.h").read_text()
    for name, c in spec["constants"].items():
        assert getattr(m, name) == c["value"]
        assert f" {name} = {c['value']}" in header
    for name, msg in spec["messages"].items():
        assert m.MsgId[name] == msg["id"]
        assert f"constexpr uint8_t {name} = 0x{msg['id']:02X};" in header
    for name, r in spec["results"].items():
        assert m.Result[name] == r["value"]
        assert f"constexpr uint8_t {name} = {r['value']};" in header


def test_every_message_fits_the_avr_buffer():
    for cls in m.MESSAGES.values():
        assert cls.FIXED_SIZE + cls.ITEM_SIZE * cls.MAX_ITEMS <= m.MAX_PAYLOAD <= 64


def test_doc_edits_do_not_change_the_hash():
    # loaded from its file: putting protocol/ on sys.path would leak into every later test
    loader_spec = importlib.util.spec_from_file_location("rovi_protocol_generate", ROOT / "protocol" / "generate.py")
    generate = importlib.util.module_from_spec(loader_spec)
    loader_spec.loader.exec_module(generate)

    spec = yaml.safe_load((ROOT / "protocol" / "spec.yaml").read_text())
    base = generate.schema_hash(spec)
    spec["messages"]["PING"]["doc"] = "changed"
    assert generate.schema_hash(spec) == base
    spec["messages"]["PING"]["fields"][0]["type"] = "u16"
    assert generate.schema_hash(spec) != base
