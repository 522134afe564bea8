"""``rovi qr make``: refusals say what to do; its JSON does not use "error" for the correction level."""

import json

import pytest

from rovi.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_names_the_level_error_correction(tmp_path, capsys):
    code, out, _ = run(capsys, "qr", "make", "hi", "-o", str(tmp_path / "a.png"), "--error", "Q")
    record = json.loads(out)
    assert code == 0 and record["error_correction"] == "Q" and "error" not in record


@pytest.mark.parametrize("text,output,message", [
    ("", "a.png", "TEXT: empty (a QR code needs a payload)"),
    ("a" * 5000, "a.png", "TEXT: 5000 bytes is too long for a QR code at error level M (at most 2331 bytes, "
                          "version 40); --error L holds the most"),
    ("hi", "noext", "give a file name ending in one of .png"),
    ("\udcc3", "a.png", "TEXT: not valid UTF-8"),
])
def test_refusals_are_one_line_exit_two(tmp_path, capsys, text, output, message):
    code, out, err = run(capsys, "qr", "make", text, "-o", str(tmp_path / output))
    assert code == 2 and out == "" and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / output).exists()


def test_capacity_limit_is_the_real_one(tmp_path, capsys):
    code, out, _ = run(capsys, "qr", "make", "a" * 2331, "-o", str(tmp_path / "max.png"))
    assert code == 0 and json.loads(out)["version"] == 40
