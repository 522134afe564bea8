"""Timer3 is shared by the core's PWM (RGB pin 5) and the watchdog marker: its rate is stated once in
board.h, matches what the Arduino core sets up, and a sketch file that changes its clock does not build.
"""

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SKETCH = ROOT / "firmware" / "rovi"
CORE = Path("/usr/share/arduino/hardware/arduino/avr")

pytestmark = pytest.mark.skipif(not shutil.which("avr-g++") or not CORE.is_dir(), reason="gcc-avr / arduino-core missing")


def board_define(name: str) -> int:
    m = re.search(rf"^#define {name} (\d+)", (SKETCH / "board.h").read_text(), re.M)
    assert m, name
    return int(m.group(1))


def compile_sketch_file(tmp_path: Path, body: str) -> subprocess.CompletedProcess:
    src = tmp_path / "probe.cpp"
    src.write_text(f'#include <Arduino.h>\n#include "board.h"\n{body}\n')
    return subprocess.run(["avr-g++", "-mmcu=atmega2560", "-DF_CPU=16000000L", "-Os", "-std=gnu++11",
                           f"-I{SKETCH}", f"-I{CORE / 'cores' / 'arduino'}", f"-I{CORE / 'variants' / 'mega'}",
                           "-c", str(src), "-o", str(tmp_path / "probe.o")],
                          capture_output=True, text=True, timeout=60)


def test_board_h_states_the_rate_the_cores_init_gives_timer3():
    wiring = (CORE / "cores" / "arduino" / "wiring.c").read_text()
    setup = wiring[wiring.index("defined(TCCR3B)"):]
    setup = setup[:setup.index("#endif")]
    # Prescaler 64 is CS31 | CS30; WGM30 alone is 8-bit phase-correct PWM (TOP 255).
    assert re.findall(r"sbi\(TCCR3B, (CS3\d)\)", setup) == ["CS31", "CS30"]
    assert re.findall(r"sbi\(TCCR3A, (WGM3\d)\)", setup) == ["WGM30"]
    assert (board_define("TIMER3_PRESCALER"), board_define("TIMER3_PWM_TOP")) == (64, 255)
    # The marker's own file takes the rate from board.h instead of typing it again.
    safety = (SKETCH / "safety.cpp").read_text()
    assert '#include "board.h"' in safety and "#define TIMER3_OVF_PER_S" not in safety


def test_a_sketch_file_that_changes_timer3s_clock_fails_to_build(tmp_path):
    ok = compile_sketch_file(tmp_path, "void f() { TIMSK3 |= _BV(TOIE3); analogWrite(5, 10); }")
    assert ok.returncode == 0, ok.stderr
    for body in ("void f() { TCCR3B = (TCCR3B & 0xF8) | _BV(CS31); }", "void f() { ICR3 = 1000; }"):
        r = compile_sketch_file(tmp_path, body)
        assert r.returncode != 0, body
        assert "Timer3_is_shared_with_the_watchdog_marker_see_board_h" in r.stderr, r.stderr
