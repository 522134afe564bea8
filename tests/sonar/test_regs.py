"""The daemon's I2C path uses the firmware's register map: rovi.sonar.regs against firmware/rovi/sonar_regs.h,
which the firmware and the simavr harness's sonar model both include."""

import re
from pathlib import Path

from rovi.link import messages as m
from rovi.sonar import regs

ROOT = Path(__file__).resolve().parents[2]


def defines(path: Path, prefix: str) -> dict[str, int]:
    text = path.read_text()
    return {name: int(value, 0) for name, value in re.findall(rf"^#define {prefix}(\w+) (0x[0-9A-Fa-f]+|\d+)", text, re.M)}


def test_every_register_of_the_firmware_header_is_the_same_in_python():
    header = defines(ROOT / "firmware" / "rovi" / "sonar_regs.h", "SONAR_")
    assert header, "no SONAR_ defines found"
    for name, value in header.items():
        assert getattr(regs, name) == value, name
    assert defines(ROOT / "firmware" / "rovi" / "board.h", "SONAR_I2C_")["ADDRESS"] == regs.ADDRESS
    assert regs.MAX_MM == m.SONAR_MAX_MM
    assert regs.RGB_REGS == 1 + 6 + 6 and regs.REG_CYCLES + 6 == regs.REG_RGB_MODE + regs.RGB_REGS


def test_the_firmware_and_the_harness_take_the_map_from_that_header():
    for path in ("firmware/rovi/sonar.cpp", "firmware/sim/sonar.c"):
        text = (ROOT / path).read_text()
        assert '#include "sonar_regs.h"' in text, path
        assert not re.search(r"^#define \w+ 0x0[0-9A-E]\b", text, re.M), path  # no register typed again
