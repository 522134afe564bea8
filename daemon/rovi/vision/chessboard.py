"""Calibration targets (a chessboard, a ChArUco board) found in images, and the lens fitted to them.

A target turns a grey image into matched (board metres, image pixels) corner pairs. The
chessboard must be seen whole; a ChArUco board (a chessboard with ArUco markers in its white
squares) may be partly hidden or cut by the frame, since each corner is named by its markers.
``calibrate`` fits ``rovi.vision.calibration.Calibration`` to the views with OpenCV's
``calibrateCamera`` and reports the reprojection error of each.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import cv2
import numpy as np

from rovi.errors import ConfigError, VisionError
from rovi.vision.calibration import Calibration

_SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.001)
MIN_VIEWS = 4
MIN_CHARUCO_CORNERS = 6  # fewer on one view pin nothing down (and homography needs 4)


def parse_board(text: str, what: str = "inner corners") -> tuple[int, int]:
    """``9x6`` -> (9, 6): across and down."""
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--board: expected COLSxROWS of {what} (like 9x6), got {text!r}") from None
    if cols < 3 or rows < 3 or cols == rows:
        # A square board's corner order is ambiguous by 90 degrees, which breaks the view poses.
        raise ConfigError(f"--board: {text}: needs at least 3x3 {what} and unequal sides")
    return cols, rows


def _window(spacing: float) -> int:
    # Half the corner spacing, so the refinement window never reaches the next corner.
    return int(max(2, min(11, spacing / 2 - 1)))


@dataclass(frozen=True)
class Chessboard:
    cols: int  # inner corners across
    rows: int  # and down
    square_m: float

    def describe(self) -> str:
        return f"{self.cols}x{self.rows} chessboard"

    def find(self, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(object points N x 3, image points N x 1 x 2) to a fraction of a pixel, or None."""
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
        ok, corners = cv2.findChessboardCorners(gray, (self.cols, self.rows), flags=flags)
        if not ok:
            return None
        grid = corners.reshape(self.rows, self.cols, 2)
        spacing = min(np.linalg.norm(np.diff(grid, axis=1), axis=2).min(),
                      np.linalg.norm(np.diff(grid, axis=0), axis=2).min())
        win = _window(spacing)
        corners = cv2.cornerSubPix(gray, corners, (win, win), (-1, -1), _SUBPIX)
        return self.points(), corners

    def points(self) -> np.ndarray:
        grid = np.zeros((self.rows * self.cols, 3), np.float32)
        grid[:, :2] = np.mgrid[0:self.cols, 0:self.rows].T.reshape(-1, 2) * self.square_m
        return grid

    def sharpness(self, gray: np.ndarray, corners: np.ndarray) -> float | None:
        """Mean width, in pixels, of the black-white edges (about 2 when sharp; blur widens it)."""
        return float(cv2.estimateChessboardSharpness(gray, (self.cols, self.rows), corners)[0][0])


@dataclass(frozen=True)
class Charuco:
    squares_x: int
    squares_y: int
    square_m: float
    marker_m: float
    dictionary: str = "DICT_5X5_100"
    _board: object = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        if not hasattr(cv2.aruco, self.dictionary):
            raise ConfigError(f"--charuco: {self.dictionary}: not an ArUco dictionary (like DICT_5X5_100)")
        if not 0 < self.marker_m < self.square_m:
            raise ConfigError("--marker-mm: must be smaller than --square-mm")
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        board = cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m, self.marker_m, dictionary)
        object.__setattr__(self, "_board", board)

    def describe(self) -> str:
        return f"{self.squares_x}x{self.squares_y} ChArUco board"

    def find(self, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        # One detector per call: OpenCV does not promise a shared one is safe across threads.
        corners, ids, _, _ = cv2.aruco.CharucoDetector(self._board).detectBoard(gray)
        if ids is None or len(ids) < MIN_CHARUCO_CORNERS:
            return None
        # detectBoard already refines each corner with a window kept inside its two black
        # squares; a wider cornerSubPix here would reach the markers' edges (measured: 5 px
        # windows put the principal point 12 px off on rendered boards).
        order = np.argsort(ids.ravel())
        obj, img = self._board.matchImagePoints(corners[order], ids[order])
        return obj.reshape(-1, 3).astype(np.float32), img.reshape(-1, 1, 2).astype(np.float32)

    def sharpness(self, gray: np.ndarray, corners: np.ndarray) -> float | None:
        """As the chessboard's, when every inner corner is seen (ids run row by row); else not known."""
        inner = (self.squares_x - 1, self.squares_y - 1)
        if len(corners) != inner[0] * inner[1]:
            return None
        return float(cv2.estimateChessboardSharpness(gray, inner, corners)[0][0])


Target = Chessboard | Charuco


@dataclass(slots=True)
class View:
    """One image offered to the calibration and what became of it."""

    name: str
    found: bool = False
    sharpness_px: float | None = None  # mean edge width across the board's edges; blur widens it
    used: bool = False
    reason: str = ""  # why it was not used
    error_px: float | None = None  # RMS reprojection error of its corners, after calibration
    corners: int = 0
    points: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    def to_json(self) -> dict:
        return {"name": self.name, "found": self.found, "used": self.used, "reason": self.reason,
                "corners": self.corners,
                "sharpness_px": None if self.sharpness_px is None else round(self.sharpness_px, 2),
                "error_px": None if self.error_px is None else round(self.error_px, 4)}


@dataclass(slots=True)
class CalibrationResult:
    calibration: Calibration
    rms_px: float
    views: list[View]

    def to_json(self) -> dict:
        c = self.calibration
        return {"width": c.width, "height": c.height, "fx": round(c.fx, 3), "fy": round(c.fy, 3),
                "cx": round(c.cx, 3), "cy": round(c.cy, 3), "dist": [round(float(v), 6) for v in c.dist],
                "rms_px": round(self.rms_px, 4), "used": sum(v.used for v in self.views),
                "views": [v.to_json() for v in self.views]}


def calibrate(images: Iterable[tuple[str, np.ndarray]], target: Target, max_blur_px: float = 4.0,
              k3: bool = False, name: str = "camera") -> CalibrationResult:
    """Calibrate from named images of one target; VisionError when too few views are usable.

    A view is rejected when the target is not found, or when its edges are wider than
    ``max_blur_px`` (OpenCV's chessboard sharpness: motion or focus blur moves corners along
    the blur, which no lens model explains). ``k3`` frees the third radial coefficient, which
    few views cannot pin down (ROS's calibrator leaves it at zero too, by default).
    """
    views: list[View] = []
    size: tuple[int, int] | None = None
    for label, image in images:
        view = View(label)
        views.append(view)
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if size is None:
            size = (gray.shape[1], gray.shape[0])
        elif (gray.shape[1], gray.shape[0]) != size:
            view.reason = f"size {gray.shape[1]}x{gray.shape[0]} differs from the first image's {size[0]}x{size[1]}"
            continue
        points = target.find(gray)
        if points is None:
            view.reason = "board not found"
            continue
        view.found, view.points, view.corners = True, points, len(points[0])
        view.sharpness_px = target.sharpness(gray, points[1])
        if view.sharpness_px is not None and view.sharpness_px > max_blur_px:
            view.reason = f"blurred (edges {view.sharpness_px:.1f} px wide > {max_blur_px})"
            continue
        view.used = True
    used = [v for v in views if v.used]
    if len(used) < MIN_VIEWS or size is None:
        raise VisionError(f"{len(used)} usable views of the {target.describe()} "
                          f"(of {len(views)} images); calibration needs at least {MIN_VIEWS}")
    flags = 0 if k3 else cv2.CALIB_FIX_K3
    rms, matrix, dist, _, _, _, _, per_view = cv2.calibrateCameraExtended(
        [v.points[0] for v in used], [v.points[1] for v in used], size, None, None, flags=flags)
    for v, err in zip(used, per_view.ravel()):
        v.error_px = float(err)
    cal = Calibration(size[0], size[1], matrix, dist.ravel()[:5].astype(np.float64), name)
    return CalibrationResult(cal, float(rms), views)


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")


def read_images(directory: str | Path) -> list[tuple[str, np.ndarray]]:
    """Every image file in ``directory`` (sorted by name), grey; ConfigError when there are none."""
    folder = Path(directory)
    if not folder.is_dir():
        raise ConfigError(f"DIR: {directory}: not a directory")
    images = []
    for path in sorted(folder.iterdir()):
        if path.suffix.lower() in IMAGE_SUFFIXES:
            image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            if image is not None:
                images.append((path.name, image))
    if not images:
        raise ConfigError(f"DIR: {directory}: no readable images (.png, .jpg, ...)")
    return images
