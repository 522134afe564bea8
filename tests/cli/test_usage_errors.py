"""Bad numbers and bad files are one error line and exit 2, never a traceback or a wrong run."""

from types import SimpleNamespace

import pytest

from rovi.cli import main


@pytest.fixture
def rovi(capsys):
    def run(*argv):
        try:
            code = main(list(argv))
        except SystemExit as exc:  # argparse's usage errors and --version
            code = exc.code
        out, err = capsys.readouterr()
        return SimpleNamespace(returncode=code, stdout=out, stderr=err)

    return run


@pytest.mark.parametrize("argv", [
    ["bench", "vision", "--frames", "-5"],       # ZeroDivisionError
    ["bench", "vision", "--frames", "0"],
    ["bench", "pipeline", "--frames", "0"],      # ran 10 000 frames
    ["bench", "vision", "--baud", "9600"],       # silently ignored
    ["bench", "link", "--seconds", "2"],
    ["bench", "firmware", "--seconds", "nan"],
    ["run", "--demo", "--duration", "nan"],      # ran for ever
    ["run", "--demo", "--duration", "inf"],
    ["run", "--demo", "--duration", "-1"],
    ["world", "run", "demo", "--duration", "nan"],
    ["world", "run", "demo", "--seeds", "0"],   # ran nothing and judged it
    ["world", "tune", "--step-deg", "4000"],
    ["emulate", "--seed", "x"],
    ["ctl", "--timeout", "nan", "status"],
    ["ctl", "lease", "inf"],
    ["ctl", "enable", "track", "--hold", "-1"],
    ["ctl", "thresholds", "pick", "-3", "4"],
], ids=lambda a: " ".join(a))
def test_bad_numbers_and_flags_exit_two_before_running(rovi, argv):
    result = rovi(*argv)
    assert result.returncode == 2 and result.stdout == ""
    assert "Traceback" not in result.stderr and result.stderr.strip().splitlines()[-1].startswith("rovi")


@pytest.mark.parametrize("text,where", [("camera: &a\n  x: *a\n", ":1: camera.x:"), ("a: &a [1, *a]\n", ":1: a[1]:")])
def test_self_referencing_anchor_is_a_config_error(rovi, tmp_path, text, where):
    path = tmp_path / "loop.yaml"
    path.write_text(text)
    result = rovi("check", "-c", str(path))
    assert result.returncode == 2
    assert result.stderr.strip() == f"{path}{where} an alias refers to its own anchor (the value would contain itself)"


def test_shared_anchor_that_is_no_loop_still_loads(tmp_path):
    from rovi.config.loader import parse_text

    src = parse_text("base: &b {x: 1}\none: *b\ntwo: {inner: *b}\n", "ok.yaml")
    assert src.problems == [] and src.data["two"]["inner"] == {"x": 1}


def test_short_version_flag(rovi):
    from rovi import __version__

    assert rovi("-V").stdout.strip() == f"rovi {__version__}"


@pytest.mark.parametrize("command", ["run", "check", "bench"])
def test_commands_have_a_description(rovi, command):
    out = rovi(command, "--help").stdout
    body = out.split("\n\n")[1]  # after the usage paragraph
    assert not body.startswith(("positional arguments", "options")), out


def test_integers_take_decimal_with_leading_zeros_and_hex():
    from rovi.cli.common import number

    parse = number(int, 0)
    assert parse("08") == 8 and parse("0x1F") == 31 and parse("12") == 12
