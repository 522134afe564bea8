"""``camera.source: images``: an unreadable file is skipped with one warning; the others play on."""

import logging

import cv2
import numpy as np
import pytest

from rovi.capture import open_source
from rovi.config.schema import CameraConfig
from rovi.errors import CaptureError


def _folder(tmp_path, names_and_values):
    for name, value in names_and_values:
        if value is None:
            (tmp_path / name).write_bytes(b"not an image")
        else:
            cv2.imwrite(str(tmp_path / name), np.full((8, 8, 3), value, np.uint8))
    return CameraConfig(source="images", path=str(tmp_path), fps=1000, realtime=False)


def test_unreadable_file_is_skipped_once_with_one_warning(tmp_path, caplog):
    cfg = _folder(tmp_path, [("a.png", 10), ("b.png", None), ("c.png", 30)])
    source = open_source(cfg)
    source.open()
    with caplog.at_level(logging.WARNING, logger="rovi.capture"):
        values = [int(source.read()[0, 0, 0]) for _ in range(6)]
    source.close()
    assert values == [10, 30, 10, 30, 10, 30]  # on through the folder, not back to its first file
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "b.png" in warnings[0]


def test_folder_with_nothing_readable_is_a_capture_error(tmp_path):
    source = open_source(_folder(tmp_path, [("a.png", None), ("b.jpg", None)]))
    source.open()
    with pytest.raises(CaptureError, match="no readable images"):
        source.read()
