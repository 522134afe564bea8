"""The CLI contract: every sub-command exists, has --help, and usage errors exit 2."""

import subprocess
import sys

import pytest

from rovi.cli import COMMANDS, build_parser, main

ROVI = [sys.executable, "-m", "rovi"]


def test_every_command_module_is_registered_and_listed_in_help():
    # A module under rovi/cli/ with register() that COMMANDS forgets would be a command nobody can run.
    import importlib
    import pkgutil

    import rovi.cli

    modules = {info.name for info in pkgutil.iter_modules(rovi.cli.__path__)
               if hasattr(importlib.import_module(f"rovi.cli.{info.name}"), "register")}
    assert modules == set(COMMANDS)
    assert {"run", "check", "detect", "link", "emulate", "sim", "bench", "qr", "world"} <= modules
    listing = build_parser().format_help()
    for name in COMMANDS:
        line = next((ln for ln in listing.splitlines() if ln.split()[:1] == [name]), None)
        assert line is not None and len(line.split()) > 1, f"{name} has no help line in rovi --help"


@pytest.mark.parametrize("command", COMMANDS)
def test_help_exits_zero(command, capsys):
    with pytest.raises(SystemExit) as exit_info:  # in-process: a subprocess each cost seconds of imports
        main([command, "--help"])
    assert exit_info.value.code == 0 and "usage: rovi" in capsys.readouterr().out


def test_help_through_the_entry_point():
    result = subprocess.run(ROVI + ["--help"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "usage: rovi" in result.stdout


@pytest.mark.parametrize("argv", [["nonsense"], ["link"], ["bench", "nothing"], ["run", "--no-such-flag"]])
def test_usage_errors_exit_two(argv):
    assert subprocess.run(ROVI + argv, capture_output=True, timeout=60).returncode == 2


@pytest.mark.parametrize("argv", [["sim", "--help"], ["link", "--help"]])
def test_simavr_help_says_what_a_pip_install_needs(argv, capsys):
    with pytest.raises(SystemExit):
        main(argv)
    assert "ROVI_SOURCE" in capsys.readouterr().out
