"""The sonar's register map, as firmware/rovi/sonar_regs.h has it (tests/sonar/test_regs.py compares them)."""

from rovi.link import messages as m

ADDRESS = 0x77  # board.h SONAR_I2C_ADDRESS
REG_DISTANCE = 0x00  # 2 bytes, little-endian, millimetres
REG_RGB_MODE = 0x02  # 0 steady, 1 breathing
REG_RGB1 = 0x03  # r, g, b of the first pixel
REG_RGB2 = 0x06  # r, g, b of the second
REG_CYCLES = 0x09  # breathing cycle per channel, 100 ms units: r1 g1 b1 r2 g2 b2
RGB_REGS = 13  # mode .. the last cycle (0x02..0x0E), written in one transfer
MAX_MM = m.SONAR_MAX_MM  # farther than this is OUT_OF_RANGE, on the MCU path too


def rgb_block(mode: int, rgb1, rgb2, cycles) -> list[int]:
    """Registers REG_RGB_MODE.. in order, as the firmware writes them for SONAR_RGB."""
    block = [int(mode), *rgb1, *rgb2, *cycles]
    if len(block) != RGB_REGS or any(not 0 <= v <= 255 for v in block):
        raise ValueError(f"sonar RGB: {RGB_REGS} registers of 0..255 expected, got {block}")
    return block
