"""The transport opens every kind of pyserial URL the README promises."""

import os
import socket
import termios
import threading
import tty

import pytest

from rovi.errors import LinkClosed
from rovi.link.transport import Transport


def _read_exactly(t: Transport, n: int) -> bytes:
    data = b""
    for _ in range(100):
        data += t.read(0.05)
        if len(data) >= n:
            break
    return data


def test_loop_url_echoes():
    t = Transport("loop://")
    t.open()
    t.write(b"\x01\x02\x00")
    assert _read_exactly(t, 3) == b"\x01\x02\x00"
    t.close()


def test_socket_url_talks_to_a_tcp_peer():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)

    def echo():
        conn, _ = server.accept()
        conn.sendall(conn.recv(64))
        conn.close()

    threading.Thread(target=echo, daemon=True).start()
    t = Transport(f"socket://127.0.0.1:{server.getsockname()[1]}")
    t.open()
    t.write(b"rovi\x00")
    assert _read_exactly(t, 5) == b"rovi\x00"
    t.close()
    server.close()


def test_pty_open_clears_hupcl_and_detects_hangup():
    master, slave = os.openpty()
    tty.setraw(slave)
    t = Transport(os.ttyname(slave))
    t.open()
    fd = t._port.fileno()
    assert not termios.tcgetattr(fd)[2] & termios.HUPCL  # closing will not reset an Arduino
    os.write(master, b"abc")
    assert _read_exactly(t, 3) == b"abc"
    os.close(master)
    os.close(slave)
    with pytest.raises(LinkClosed):
        for _ in range(50):
            t.read(0.02)
    t.close()


def test_unopenable_port_is_link_closed():
    with pytest.raises(LinkClosed, match="cannot open"):
        Transport("/dev/does-not-exist").open()


def test_only_a_real_serial_device_counts_as_resetting_the_board_on_open(tmp_path):
    master, slave = os.openpty()
    try:
        pty = os.ttyname(slave)
        (tmp_path / "rovi-mcu").symlink_to(pty)  # the udev-style name of a pty (rovi sim --link)
        assert not Transport(pty).resets_on_open
        assert not Transport(str(tmp_path / "rovi-mcu")).resets_on_open
    finally:
        os.close(master)
        os.close(slave)
    assert not Transport("socket://127.0.0.1:9").resets_on_open
    assert not Transport("loop://").resets_on_open
    # Not there yet (a USB adapter being plugged in): assume the real thing, stay silent at first.
    assert Transport("/dev/ttyACM-not-plugged-in").resets_on_open
    if os.path.exists("/dev/ttyS0"):
        assert Transport("/dev/ttyS0").resets_on_open
