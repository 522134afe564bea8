"""A fake I2C bus at smbus2's interface (no I2C hardware or kernel module here), with a Hiwonder sonar on it.

``FakeSMBus`` has ``smbus2.SMBus``'s method signatures (tests/sonar/test_i2c.py checks that) and takes
real ``smbus2.i2c_msg`` objects in ``i2c_rdwr``. The device on it answers as its ``mode`` says:
``ok``, ``nak`` (the kernel's EREMOTEIO for an unacknowledged address), ``timeout`` (the call blocks
``delay_s``, then ETIMEDOUT, as an adapter does when SCL is held), ``hang`` (the call blocks until
``release`` is set), or ``garbage`` (whatever 16-bit value ``garbage`` holds).
"""

from __future__ import annotations

import errno
import threading
import time

from smbus2.smbus2 import I2C_M_RD

from rovi.sonar import regs


class FakeSonar:
    def __init__(self, mm: int = 1000, address: int = regs.ADDRESS):
        self.mm, self.address = mm, address
        self.mode = "ok"
        self.delay_s = 0.2
        self.garbage = 0xFFFF
        self.release = threading.Event()
        self.regs = bytearray(0x0F)
        self.pointer = 0
        self.transfers: list[tuple[str, int, bytes]] = []  # (kind, address, bytes)
        self.lock = threading.Lock()

    def _fail_or_wait(self, address: int) -> None:
        if address != self.address or self.mode == "nak":
            raise OSError(errno.EREMOTEIO, "Remote I/O error")
        if self.mode == "timeout":
            time.sleep(self.delay_s)
            raise OSError(errno.ETIMEDOUT, "Connection timed out")
        if self.mode == "hang":
            self.release.wait(30)
            raise OSError(errno.ETIMEDOUT, "Connection timed out")

    def write(self, address: int, data: bytes) -> None:
        self._fail_or_wait(address)
        with self.lock:
            self.transfers.append(("write", address, bytes(data)))
            self.pointer = data[0]
            for i, value in enumerate(data[1:]):
                reg = self.pointer + i
                if regs.REG_RGB_MODE <= reg < len(self.regs):  # the distance is read-only
                    self.regs[reg] = value

    def read(self, address: int, length: int) -> bytes:
        self._fail_or_wait(address)
        mm = self.garbage if self.mode == "garbage" else self.mm
        with self.lock:
            self.regs[regs.REG_DISTANCE:regs.REG_DISTANCE + 2] = (mm & 0xFFFF).to_bytes(2, "little")
            out = bytes(self.regs[(self.pointer + i) % len(self.regs)] for i in range(length))
            self.transfers.append(("read", address, out))
        return out


class FakeSMBus:
    """``smbus2.SMBus`` for one bus with ``device`` on it; ``FakeSMBus.opened`` lists the bus numbers opened."""

    def __init__(self, bus=None, force=False, device: FakeSonar | None = None):
        self.bus, self.force, self.device = bus, force, device
        self.closed = False

    def open(self, bus):
        self.bus = bus

    def close(self):
        self.closed = True

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc_val, exc_tb):
        self.close()

    def i2c_rdwr(self, *i2c_msgs):
        for msg in i2c_msgs:
            if msg.flags & I2C_M_RD:
                data = self.device.read(msg.addr, msg.len)
                for i, value in enumerate(data):
                    msg.buf[i] = bytes([value])
            else:
                self.device.write(msg.addr, bytes(msg))

    def write_i2c_block_data(self, i2c_addr, register, data, force=None):
        self.device.write(i2c_addr, bytes([register, *data]))

    def read_i2c_block_data(self, i2c_addr, register, length, force=None):
        self.device.write(i2c_addr, bytes([register]))
        return list(self.device.read(i2c_addr, length))

    def write_byte_data(self, i2c_addr, register, value, force=None):
        self.device.write(i2c_addr, bytes([register, value]))

    def read_byte_data(self, i2c_addr, register, force=None):
        return self.read_i2c_block_data(i2c_addr, register, 1)[0]
