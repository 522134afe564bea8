"""``rovi link``: usage errors are one line and exit 2; every action prints JSON; options go anywhere."""

import json
from types import SimpleNamespace

import pytest

from rovi.cli import main


@pytest.fixture
def rovi(capsys):
    """rovi.cli.main in this process (the emulator is threads): returncode, stdout, stderr."""

    def run(*argv):
        try:
            code = main(list(argv))
        except SystemExit as exc:  # argparse's usage errors
            code = exc.code
        out, err = capsys.readouterr()
        return SimpleNamespace(returncode=code, stdout=out, stderr=err)

    return run


@pytest.mark.parametrize("argv", [
    ["link", "--port", "emulator", "--link-timeout-ms", "-5", "info"],
    ["link", "--port", "emulator", "--link-timeout-ms", "99999999", "info"],
    ["link", "--port", "emulator", "--link-timeout-ms", "0", "info"],   # was silently ignored
    ["link", "--port", "emulator", "ping", "-n", "0"],                   # pinged once
    ["link", "--port", "emulator", "watch", "--seconds", "nan"],
    ["link", "--port", "emulator", "motors", "1", "--seconds", "nan"],
    ["link", "--port", "/nonexistent/tty", "info"],
    ["link", "info"],                                                    # no --port
    ["emulate", "--schema-hash", "zz"],
    ["emulate", "--drop", "5"],
    ["emulate", "--corrupt", "nan"],  # parsed before anything starts
], ids=lambda a: " ".join(a[1:]))
def test_bad_input_is_an_error_line_and_exit_two(rovi, argv):
    result = rovi(*argv)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1].count("[Errno") <= 1


def test_missing_device_says_why(rovi):
    err = rovi("link", "--port", "/dev/rovi-no-such-tty", "info").stderr
    assert "no such device" in err and len(err.strip().splitlines()) == 1


def test_options_after_the_action_and_codes_with_names(rovi):
    result = rovi("link", "info", "--port", "emulator")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["reset_cause_name"] == "power_on" and info["shutdown_reason_name"] == "none"
    assert info["firmware"] == f"{info['fw_major']}.{info['fw_minor']}.{info['fw_patch']}"


@pytest.mark.parametrize("argv,action", [(["stop"], "stop"), (["beep", "1000", "10"], "beep"),
                                         (["rgb", "0", "1", "2", "3"], "rgb")])
def test_acting_commands_print_json_on_success(rovi, argv, action):
    result = rovi("link", "--port", "emulator", *argv)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout) | {"seq": 0} == {"action": action, "ok": True, "seq": 0}


def test_refused_servo_is_said_once(rovi):
    result = rovi("link", "--port", "emulator", "servo", "99", "1500", "100")
    assert result.returncode == 1 and result.stdout == ""
    assert len(result.stderr.strip().splitlines()) == 1 and "refused" in result.stderr


def test_positionals_have_help(rovi):
    for action, words in (("motors", "PWM"), ("beep", "frequency"), ("rgb", "pixel"), ("servo", "pulse width")):
        assert words in rovi("link", action, "--help").stdout
    assert "lift the robot" in rovi("link", "demo", "--help").stdout
