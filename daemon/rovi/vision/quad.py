"""Helpers for detectors whose result is a four-cornered outline (QR codes, tags)."""

from __future__ import annotations

import cv2
import numpy as np

from rovi.vision.base import Style, put_label


def bbox_of(points: np.ndarray) -> tuple[int, int, int, int]:
    """Smallest whole-pixel ``(x, y, w, h)`` that holds every point."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    x0, y0 = np.floor(pts.min(axis=0)).astype(int)
    x1, y1 = np.ceil(pts.max(axis=0)).astype(int)
    return int(x0), int(y0), int(x1 - x0), int(y1 - y0)


def draw_outline(out: np.ndarray, corners, detector: str, label: str, colour=(0, 255, 0)) -> None:
    """The outline, a dot on the first (symbol top-left) corner and ``detector: label`` (ASCII) beside it."""
    style = Style.of(out)
    pts = np.array(corners, dtype=np.int32).reshape(-1, 1, 2)
    cv2.polylines(out, [pts], True, colour, style.px(2))
    cv2.circle(out, (int(pts[0, 0, 0]), int(pts[0, 0, 1])), style.px(4), (0, 0, 255), -1)
    put_label(out, detector, label, colour, bbox_of(corners))
