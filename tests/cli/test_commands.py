"""The CLI contract: every sub-command exists, has --help, and usage errors exit 2."""

import subprocess
import sys

import pytest

from rovi.cli import COMMANDS, build_parser

ROVI = [sys.executable, "-m", "rovi"]


def test_every_contract_command_is_registered():
    choices = build_parser()._subparsers._group_actions[0].choices
    assert set(COMMANDS) == {"run", "check", "detect", "link", "emulate", "sim", "bench", "qr", "world"}
    assert set(choices) == set(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_help_exits_zero(command):
    result = subprocess.run(ROVI + [command, "--help"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "usage: rovi" in result.stdout


@pytest.mark.parametrize("argv", [["nonsense"], ["link"], ["bench", "nothing"], ["run", "--no-such-flag"]])
def test_usage_errors_exit_two(argv):
    assert subprocess.run(ROVI + argv, capture_output=True, timeout=60).returncode == 2
