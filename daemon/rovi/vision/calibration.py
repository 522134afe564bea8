"""Camera calibration: chessboard views in, intrinsics and distortion out, in ROS ``camera_info`` YAML.

One loader (``load_calibration``) serves every reader of a calibration file: the daemon's
``camera.calibration``, the AprilTag detector's pose, and the simulated world's camera. The
file layout is the one ROS's ``camera_calibration`` writes and ``camera_calibration_parsers``
reads (``image_width``, ``camera_matrix: {rows, cols, data}``, ``distortion_model``...), so a
file from either side works on the other.

Pixel convention is OpenCV's: pixel centres at integer coordinates. A calibration made at one
resolution applies at another of the same aspect ratio (the camera's binned modes): the
matrix scales with the pixel centres (``cx' = s*cx + (s-1)/2``), distortion does not change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Literal

import cv2
import numpy as np

from rovi.config.fields import Context, opt
from rovi.config.loader import KeyPath
from rovi.errors import ConfigError, VisionError

DIST_COUNTS = (0, 4, 5, 8, 12, 14)  # the lengths OpenCV's distortion vector may have


# ---------------------------------------------------------------------------- the file


@dataclass
class _Matrix:
    rows: int = opt(lo=1, hi=4)
    cols: int = opt(lo=1, hi=14)
    data: list[float] = opt(factory=list)

    def validate(self, ctx: Context, path: KeyPath) -> None:
        if len(self.data) != self.rows * self.cols:
            ctx.problem(path + ("data",), f"has {len(self.data)} numbers, rows x cols is {self.rows * self.cols}")


@dataclass
class CameraInfoFile:
    """The ROS ``camera_info`` YAML layout (monocular: rectification is the identity)."""

    image_width: int = opt(lo=1, hi=16384)
    image_height: int = opt(lo=1, hi=16384)
    camera_matrix: _Matrix = opt()
    camera_name: str = opt("camera")
    distortion_model: Literal["plumb_bob", "rational_polynomial"] = opt("plumb_bob")
    distortion_coefficients: _Matrix | None = None
    rectification_matrix: _Matrix | None = None
    projection_matrix: _Matrix | None = None

    def validate(self, ctx: Context, path: KeyPath) -> None:
        k = self.camera_matrix
        if (k.rows, k.cols) != (3, 3):
            ctx.problem(path + ("camera_matrix",), f"must be 3x3, got {k.rows}x{k.cols}")
        elif not (k.data[0] > 0 and k.data[4] > 0):
            ctx.problem(path + ("camera_matrix", "data"), "fx (data[0]) and fy (data[4]) must be positive")
        elif not all(math.isfinite(v) for v in k.data):
            ctx.problem(path + ("camera_matrix", "data"), "must be finite numbers")
        d = self.distortion_coefficients
        if d is not None and len(d.data) not in DIST_COUNTS:
            ctx.problem(path + ("distortion_coefficients", "data"),
                        f"takes {', '.join(map(str, DIST_COUNTS[1:]))} coefficients, got {len(d.data)}")


@dataclass
class Calibration:
    """Intrinsics of one camera at one resolution. ``dist`` is OpenCV's order (k1 k2 p1 p2 [k3 ...])."""

    width: int
    height: int
    matrix: np.ndarray  # 3x3
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    name: str = "camera"
    source: str = ""  # the file it came from, for messages
    _maps: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def fx(self) -> float:
        return float(self.matrix[0, 0])

    @property
    def fy(self) -> float:
        return float(self.matrix[1, 1])

    @property
    def cx(self) -> float:
        return float(self.matrix[0, 2])

    @property
    def cy(self) -> float:
        return float(self.matrix[1, 2])

    @property
    def distorted(self) -> bool:
        return bool(np.any(self.dist != 0))

    def fits(self, width: int, height: int) -> bool:
        """True when a ``width`` x ``height`` image is this camera at the same or another binning."""
        return abs(width * self.height - height * self.width) <= max(self.width, self.height) // 100

    def scaled(self, width: int, height: int) -> "Calibration":
        if (width, height) == (self.width, self.height):
            return self
        if not self.fits(width, height):
            raise VisionError(f"{self.source or 'calibration'}: made at {self.width}x{self.height}, "
                              f"not usable at {width}x{height} (another aspect ratio)")
        key = ("scaled", width, height)
        if key in self._maps:
            return self._maps[key]
        s = width / self.width
        k = self.matrix.copy()
        k[0, 0] *= s
        k[1, 1] *= s
        k[0, 2] = s * k[0, 2] + (s - 1) / 2
        k[1, 2] = s * k[1, 2] + (s - 1) / 2
        self._maps[key] = Calibration(width, height, k, self.dist.copy(), self.name, self.source)
        return self._maps[key]

    def undistort(self, image: np.ndarray) -> np.ndarray:
        """The pinhole view (same matrix) of a frame from this camera; maps are built once."""
        cal = self.scaled(image.shape[1], image.shape[0])
        if not cal.distorted:
            return image
        key = ("undistort", cal.width, cal.height)
        if key not in self._maps:
            self._maps[key] = cv2.initUndistortRectifyMap(cal.matrix, cal.dist, None, cal.matrix,
                                                          (cal.width, cal.height), cv2.CV_16SC2)
        m1, m2 = self._maps[key]
        return cv2.remap(image, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def pinhole_cover(self) -> tuple[int, int, int, int]:
        """(width, height, left, top) of the pinhole frame, with this matrix shifted by (left, top),
        that holds every ray this lens sees: a renderer draws that, and ``distort`` bends it into
        this camera's frame without stretching the edges (a barrel lens sees past the pinhole frame)."""
        w, h = self.width, self.height
        edge = np.concatenate([np.stack([np.arange(0, w, 4), np.zeros_like(np.arange(0, w, 4))], 1),
                               np.stack([np.arange(0, w, 4), np.full_like(np.arange(0, w, 4), h - 1)], 1),
                               np.stack([np.zeros_like(np.arange(0, h, 4)), np.arange(0, h, 4)], 1),
                               np.stack([np.full_like(np.arange(0, h, 4), w - 1), np.arange(0, h, 4)], 1)])
        ideal = self._ideal_points(edge.astype(np.float32)).reshape(-1, 2)
        left = int(math.ceil(max(0.0, -float(ideal[:, 0].min())))) + 1
        top = int(math.ceil(max(0.0, -float(ideal[:, 1].min())))) + 1
        right = int(math.ceil(max(float(w - 1), float(ideal[:, 0].max())))) + 2
        bottom = int(math.ceil(max(float(h - 1), float(ideal[:, 1].max())))) + 2
        return left + right, top + bottom, left, top

    def distort(self, ideal: np.ndarray, left: int = 0, top: int = 0) -> np.ndarray:
        """What this camera sees, given the pinhole image ``ideal`` with this matrix (its principal
        point moved by ``left``, ``top``, as ``pinhole_cover`` gives): the renderers' lens."""
        # With an offset, ``ideal`` is this calibration's cover frame; without, a frame of its own size.
        cal = self if (left or top) else self.scaled(ideal.shape[1], ideal.shape[0])
        if not cal.distorted:
            return ideal
        key = ("distort", cal.width, cal.height, left, top)
        if key not in self._maps:
            # For each output (distorted) pixel, where its ray lands in the pinhole image.
            xs, ys = np.meshgrid(np.arange(cal.width, dtype=np.float32), np.arange(cal.height, dtype=np.float32))
            pts = np.stack([xs.ravel(), ys.ravel()], axis=1)
            maps = cal._ideal_points(pts).reshape(cal.height, cal.width, 2) + np.float32([left, top])
            self._maps[key] = cv2.convertMaps(maps[..., 0].copy(), maps[..., 1].copy(), cv2.CV_16SC2)
        m1, m2 = self._maps[key]
        return cv2.remap(ideal, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def _ideal_points(self, pixels: np.ndarray) -> np.ndarray:
        """Distorted pixels (N x 2) -> where a pinhole camera with the same matrix sees their rays."""
        stop = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-6)
        return cv2.undistortPoints(pixels.reshape(-1, 1, 2).astype(np.float32), self.matrix, self.dist,
                                   None, None, self.matrix, stop).reshape(-1, 2)

    def to_yaml(self, comment: str = "") -> str:
        """The ROS ``camera_info`` layout; ``comment`` lines go first, as YAML comments."""
        size = (self.width, self.height)
        projection, _ = cv2.getOptimalNewCameraMatrix(self.matrix, self.dist, size, 0.0, size)
        p = np.hstack([projection, np.zeros((3, 1))])
        model = "rational_polynomial" if len(self.dist) == 8 else "plumb_bob"

        def block(name: str, rows: int, cols: int, values: np.ndarray) -> str:
            data = ", ".join(f"{float(v):.8g}" for v in np.ravel(values))
            return f"{name}:\n  rows: {rows}\n  cols: {cols}\n  data: [{data}]\n"

        head = "".join(f"# {line}\n" for line in comment.splitlines())
        return (f"{head}image_width: {self.width}\nimage_height: {self.height}\ncamera_name: {self.name}\n"
                + block("camera_matrix", 3, 3, self.matrix)
                + f"distortion_model: {model}\n"
                + block("distortion_coefficients", 1, len(self.dist), self.dist)
                + block("rectification_matrix", 3, 3, np.eye(3))
                + block("projection_matrix", 3, 4, p))


def load_calibration(path: str | Path) -> Calibration:
    """A ROS ``camera_info`` YAML file; ConfigError with ``file:line: key: problem`` when it is not one."""
    from rovi.config import load_typed

    info = load_typed(path, CameraInfoFile, "calibration")
    dist = info.distortion_coefficients.data if info.distortion_coefficients else []
    return Calibration(info.image_width, info.image_height,
                       np.array(info.camera_matrix.data, dtype=np.float64).reshape(3, 3),
                       np.array(dist or [0.0] * 5, dtype=np.float64), info.camera_name, str(path))


# ---------------------------------------------------------------------------- calibrating


def parse_board(text: str) -> tuple[int, int]:
    """``9x6`` -> (9, 6): inner corners across and down."""
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--board: expected COLSxROWS of inner corners (like 9x6), got {text!r}") from None
    if cols < 3 or rows < 3 or cols == rows:
        # A square board's corner order is ambiguous by 90 degrees, which breaks the view poses.
        raise ConfigError(f"--board: {text}: needs at least 3x3 inner corners and unequal sides")
    return cols, rows


@dataclass(slots=True)
class View:
    """One image offered to the calibration and what became of it."""

    name: str
    found: bool = False
    sharpness_px: float | None = None  # mean edge width across the board's edges; blur widens it
    used: bool = False
    reason: str = ""  # why it was not used
    error_px: float | None = None  # RMS reprojection error of its corners, after calibration
    corners: np.ndarray | None = field(default=None, repr=False)

    def to_json(self) -> dict:
        return {"name": self.name, "found": self.found, "used": self.used, "reason": self.reason,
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


_SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.001)
MIN_VIEWS = 4


def find_board(gray: np.ndarray, board: tuple[int, int]) -> np.ndarray | None:
    """The board's inner corners to a fraction of a pixel (N x 1 x 2 float32), or None."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    ok, corners = cv2.findChessboardCorners(gray, board, flags=flags)
    if not ok:
        return None
    # Half the smallest corner spacing, so the window never reaches the next corner.
    grid = corners.reshape(board[1], board[0], 2)
    spacing = min(np.linalg.norm(np.diff(grid, axis=1), axis=2).min(), np.linalg.norm(np.diff(grid, axis=0), axis=2).min())
    win = int(max(2, min(11, spacing / 2 - 1)))
    return cv2.cornerSubPix(gray, corners, (win, win), (-1, -1), _SUBPIX)


def sharpness(gray: np.ndarray, board: tuple[int, int], corners: np.ndarray) -> float:
    """Mean width, in pixels, of the board's black-white edges (about 2 when sharp; blur widens it)."""
    return float(cv2.estimateChessboardSharpness(gray, board, corners)[0][0])


def board_points(board: tuple[int, int], square_m: float) -> np.ndarray:
    cols, rows = board
    grid = np.zeros((rows * cols, 3), np.float32)
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square_m
    return grid


def calibrate(images: Iterable[tuple[str, np.ndarray]], board: tuple[int, int], square_mm: float,
              max_blur_px: float = 4.0, k3: bool = False, name: str = "camera") -> CalibrationResult:
    """Calibrate from named images of one chessboard; VisionError when too few views are usable.

    A view is rejected when the board is not found, or when its edges are wider than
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
        corners = find_board(gray, board)
        if corners is None:
            view.reason = "board not found"
            continue
        view.found, view.corners = True, corners
        view.sharpness_px = sharpness(gray, board, corners)
        if view.sharpness_px > max_blur_px:
            view.reason = f"blurred (edges {view.sharpness_px:.1f} px wide > {max_blur_px})"
            continue
        view.used = True
    used = [v for v in views if v.used]
    if len(used) < MIN_VIEWS or size is None:
        raise VisionError(f"{len(used)} usable views of the {board[0]}x{board[1]} board "
                          f"(of {len(views)} images); calibration needs at least {MIN_VIEWS}")
    obj = board_points(board, square_mm / 1000.0)
    flags = 0 if k3 else cv2.CALIB_FIX_K3
    rms, matrix, dist, _, _, _, _, per_view = cv2.calibrateCameraExtended(
        [obj] * len(used), [v.corners for v in used], size, None, None, flags=flags)
    for v, err in zip(used, per_view.ravel()):
        v.error_px = float(err)
    cal = Calibration(size[0], size[1], matrix, dist.ravel()[:5].astype(np.float64), name)
    return CalibrationResult(cal, float(rms), views)


def read_images(directory: str | Path) -> list[tuple[str, np.ndarray]]:
    """Every image file in ``directory`` (sorted by name); ConfigError when there are none."""
    folder = Path(directory)
    if not folder.is_dir():
        raise ConfigError(f"DIR: {directory}: not a directory")
    images = []
    for path in sorted(folder.iterdir()):
        if path.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm"):
            image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            if image is not None:
                images.append((path.name, image))
    if not images:
        raise ConfigError(f"DIR: {directory}: no readable images (.png, .jpg, ...)")
    return images
