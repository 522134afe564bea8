"""``rovi ctl`` against ``rovi run`` (a separate process: synthetic camera, built-in emulator) over its unix socket."""

import contextlib
import io
import json
import os
import signal
import stat
import subprocess
import sys
import time

import pytest

from rovi.cli import main
from rovi.link.control import wait_until

from tests.control.conftest import CONFIG
from tests.service.conftest import DaemonProcess


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ctl")
    sock = folder / "run" / "control.sock"  # the folder does not exist yet: the daemon makes it
    path = folder / "rovi.yaml"
    path.write_text(CONFIG.replace("control: {socket: null}", f"control: {{socket: {sock}}}"))
    proc = DaemonProcess(path)
    try:
        assert proc.wait_event("ready", timeout=30), proc.log()
        yield proc, sock
    finally:
        assert proc.terminate() == 0, proc.log()
    assert not sock.exists()  # removed on the way out


def ctl_process(sock, *args, client="pytest"):
    return subprocess.run([sys.executable, "-m", "rovi", "ctl", "--socket", str(sock), "--client", client, *args],
                          capture_output=True, text=True, timeout=30)


def ctl(sock, *args, client="pytest"):
    """``rovi ctl`` through the CLI's own main in this process (a process start costs ~0.6 s): same
    parser, socket client, output and exit code; ``ctl_process`` checks the real command once."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["ctl", "--socket", str(sock), "--client", client, *args])
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def test_status_is_json_and_the_socket_is_group_permissioned(daemon):
    proc, sock = daemon
    out = ctl_process(sock, "status")
    assert out.returncode == 0, out.stderr
    status = json.loads(out.stdout)
    assert status["link"] == "up" and status["behaviours"][1]["name"] == "color_track"
    assert stat.S_IMODE(os.stat(sock).st_mode) == 0o660


def test_changes_are_applied_logged_and_refusals_exit_2_naming_the_field(daemon):
    proc, sock = daemon
    out = ctl(sock, "set", "color_track", "deadband=0.9")
    assert out.returncode == 2 and "behaviours.color_track.deadband" in out.stderr and not out.stdout
    out = ctl(sock, "set", "color_track", "deadband=0.2", "forward_mps=0.05", client="maria")
    assert out.returncode == 0 and json.loads(out.stdout)["params"]["deadband"] == 0.2
    assert proc.wait_event("control")
    assert any("set color_track deadband=0.2" in line and "ctl:maria (uid" in line for line in proc.events("control"))
    assert ctl(sock, "disable", "nope").returncode == 2


def test_estop_latches_until_resume(daemon):
    proc, sock = daemon
    assert json.loads(ctl(sock, "estop").stdout)["estop"] is True
    assert ctl(sock, "run").returncode == 0
    status = json.loads(ctl(sock, "status").stdout)
    assert status["state"] == "estop" and status["decision"] == "estop"
    assert json.loads(ctl(sock, "resume").stdout)["estop"] is False
    assert json.loads(ctl(sock, "status").stdout)["state"] == "running"


def test_thresholds_show_and_set(daemon):
    proc, sock = daemon
    shown = json.loads(ctl(sock, "thresholds").stdout)
    red = shown["colors"]["red"]
    out = ctl(sock, "thresholds", "set", "red", "--min", ",".join(map(str, red["min"])), "--max", "255,255,255")
    assert out.returncode == 0 and json.loads(out.stdout)["applied"] is True
    bad = ctl(sock, "thresholds", "set", "red", "--min", "0,0,0", "--max", "300,0,0")
    assert bad.returncode == 2 and "max: channel L: 300 is outside 0-255" in bad.stderr


def test_watch_streams_detections_and_decisions_as_json_lines(daemon):
    proc, sock = daemon
    out = ctl(sock, "watch", "--count", "3")
    assert out.returncode == 0, out.stderr
    lines = [json.loads(line) for line in out.stdout.splitlines()]
    assert len(lines) == 3 and lines[0]["seq"] < lines[1]["seq"] < lines[2]["seq"]
    assert any(d["label"] == "red" for d in lines[-1]["detections"]) and "motors" in lines[-1]["decision"]


def test_no_daemon_exits_1_with_a_plain_message(tmp_path):
    out = ctl_process(tmp_path / "none.sock", "status")
    assert out.returncode == 1 and "cannot reach the daemon" in out.stderr and "Traceback" not in out.stderr


def test_hold_keeps_a_behaviour_on_while_the_command_lives_and_stops_it_when_it_dies(daemon):
    proc, sock = daemon
    assert ctl(sock, "disable", "color_track").returncode == 0
    holder = subprocess.Popen([sys.executable, "-m", "rovi", "ctl", "--socket", str(sock), "--client", "joystick",
                               "enable", "color_track", "--hold", "0.6"], stdout=subprocess.PIPE, text=True,
                              start_new_session=True)
    try:
        first = json.loads(holder.stdout.readline())
        assert first["enabled"] is True and first["hold_s"] == 0.6
        time.sleep(1.5)  # well past the lease: the heartbeats keep it
        assert next(b for b in json.loads(ctl(sock, "status").stdout)["behaviours"]
                    if b["name"] == "color_track")["enabled"]
    finally:
        os.killpg(holder.pid, signal.SIGKILL)  # as a dropped ssh session would leave it
        holder.wait(5)
    assert wait_until(lambda: not next(b for b in json.loads(ctl(sock, "status").stdout)["behaviours"]
                                       if b["name"] == "color_track")["enabled"], 5)
    assert proc.wait_event("control", timeout=5)
    assert wait_until(lambda: any("expired" in line and "stopped color_track by ctl:joystick" in line
                                  for line in proc.events("control")), 5)
    assert ctl(sock, "enable", "color_track").returncode == 0
