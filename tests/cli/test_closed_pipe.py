"""A command whose stdout reader goes away (``rovi … | head -1``) exits quietly: no traceback, no hang."""

import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

ROVI = [sys.executable, "-m", "rovi"]


@pytest.fixture(scope="module")
def image(tmp_path_factory):
    path = tmp_path_factory.mktemp("img") / "qr.png"
    subprocess.run(ROVI + ["qr", "make", "hello", "-o", str(path)], check=True, capture_output=True, timeout=30)
    return str(path)


def _run_into_closed_pipe(argv, timeout=30):
    """Run with stdout a pipe whose read end is already closed: every write fails with EPIPE."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        proc = subprocess.Popen(argv, stdout=write_end, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True)
    finally:
        os.close(write_end)
    try:
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
    return proc.returncode, err


# One command per way of printing: the main thread's loop (detect; qr read, bench, world, check and
# link info print the same way, through rovi.cli.main's handler) and the daemon's report behaviour.
# The link I/O thread's case is test_head_of_link_watch_returns_at_once.
@pytest.mark.parametrize("argv", [
    ["detect", "--detectors", "qr", "--json", "{image}", "{image}"],
    ["run", "--demo", "--duration", "60", "--print"],  # the report failed on every frame, for the minute
], ids=lambda a: " ".join(a).replace("{image}", "IMG"))
def test_closed_pipe_is_a_quiet_exit(argv, image):
    argv = [a.replace("{image}", image) for a in argv]
    rc, err = _run_into_closed_pipe(ROVI + argv)
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert rc == 1, err


def test_head_of_link_watch_returns_at_once():
    proc = subprocess.Popen(ROVI + ["link", "--port", "emulator", "watch"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert json.loads(proc.stdout.readline())["message"] in ("ENCODERS", "SONAR", "STATUS", "ERROR")
        proc.stdout.close()  # what head -1 does after its line
        proc.wait(timeout=15)
        assert "Traceback" not in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
