"""``rovi emulate`` serves its pty whether or not anything controls it on stdin."""

import json
import os
import signal
import subprocess
import sys
import time

ROVI = [sys.executable, "-m", "rovi"]


def test_emulate_keeps_running_at_stdin_eof_until_sigterm(tmp_path):
    out = tmp_path / "out.jsonl"
    with open(out, "w") as stdout:  # `rovi emulate --json > out &` in a script
        proc = subprocess.Popen(ROVI + ["emulate", "--json"], stdin=subprocess.DEVNULL, stdout=stdout,
                                stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 15
        while not out.read_text().strip() and time.monotonic() < deadline:
            time.sleep(0.05)
        pty = json.loads(out.read_text().splitlines()[0])["pty"]
        time.sleep(1.0)
        assert proc.poll() is None, "exited at stdin EOF"
        from rovi.link.robot import open_robot

        robot = open_robot(pty)  # someone connects later and is answered
        try:
            assert robot.identify.motors > 0
        finally:
            robot.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
    assert os.path.exists(out)
