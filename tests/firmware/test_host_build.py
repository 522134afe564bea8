"""The firmware: its AVR build within budget, the protocol core built for the host with its
unit tests over the golden vectors, and a short fuzz smoke run. `make -C firmware all` (called
by `make test`) runs the full-length fuzz.
"""

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "firmware"


def make(*args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "-C", str(FIRMWARE), "--no-print-directory", *args],
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.timeout(300)
def test_host_tests_pass_every_vector():
    if not shutil.which("g++"):
        pytest.skip("g++ missing")
    r = make("host-test")
    assert r.returncode == 0, r.stdout + r.stderr
    m = re.search(r"host tests: (\d+) vectors, (\d+) checks, (\d+) failed", r.stdout)
    assert m, r.stdout
    vectors, checks, failed = map(int, m.groups())
    expected = sum(len(json.loads(p.read_text())) for p in (ROOT / "protocol" / "vectors").glob("*.json"))
    assert vectors == expected
    assert checks > 1000
    assert failed == 0


@pytest.mark.timeout(300)
def test_fuzz_smoke_finds_no_crash():
    if not shutil.which("clang++"):
        pytest.skip("clang++ missing")
    r = make("fuzz", "FUZZ_SECONDS=2")
    assert r.returncode == 0, r.stdout + r.stderr
    runs = re.findall(r"fuzz (\w+): (\d+) executions in \d+ s, no crash", r.stdout)
    assert {name for name, _ in runs} == {"frame", "link"}, r.stdout
    assert all(int(n) > 0 for _, n in runs)


@pytest.mark.timeout(300)
def test_avr_build_fits_the_budget():
    if not shutil.which("avr-gcc") or not Path("/usr/share/arduino/Arduino.mk").exists():
        pytest.skip("gcc-avr / arduino-mk missing")
    r = make("elf")
    assert r.returncode == 0, r.stdout + r.stderr
    m = re.search(r"flash (\d+) / (\d+) bytes .*static RAM (\d+) / (\d+) bytes", r.stdout)
    assert m, r.stdout
    flash, flash_max, ram, ram_max = map(int, m.groups())
    assert (flash_max, ram_max) == (32768, 4096)
    assert 0 < flash <= flash_max and 0 < ram <= ram_max
    assert (FIRMWARE / "build" / "rovi.elf").stat().st_size > 0
