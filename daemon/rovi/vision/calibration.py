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
from typing import Literal

import cv2
import numpy as np

from rovi.config.fields import Context, opt
from rovi.config.loader import KeyPath
from rovi.errors import VisionError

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
