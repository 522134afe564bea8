"""``rovi detect``: its help names the detectors; annotated files say which input they came from."""

import json

import cv2
import numpy as np
import pytest

from rovi.cli import main
from rovi.vision.base import known_detectors


def test_help_lists_every_detector(capsys):
    with pytest.raises(SystemExit):
        main(["detect", "--help"])
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("detectors:"))
    assert line == "detectors: " + ", ".join(known_detectors())


def test_annotation_name_keeps_the_input_extension(tmp_path, capsys):
    grey = np.full((40, 40, 3), 128, np.uint8)
    for name in ("scene.png", "scene.jpg"):
        cv2.imwrite(str(tmp_path / name), grey)
    out = tmp_path / "drawn"
    assert main(["detect", "--json", "--detectors", "qr", "--annotate", str(out),
                 str(tmp_path / "scene.png"), str(tmp_path / "scene.jpg")]) == 0
    records = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["annotated"] for r in records] == [str(out / "scene.png"), str(out / "scene.jpg.png")]
