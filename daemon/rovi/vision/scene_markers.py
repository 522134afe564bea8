"""Synthetic frames with QR codes and AprilTags at known poses, and their ground truth.

Each marker is a flat square in front of a pinhole camera. Its bitmap (generated here:
segno for QR, ``cv2.aruco.generateImageMarker`` for tags) is perspective-warped into the
frame at a supersampled resolution and then area-downscaled, so edges are anti-aliased
the way a real lens blurs them. The truth holds the projected corners, centre and pose.

Pose convention (the one OpenCV's IPPE_SQUARE uses): marker frame x to the right, y up,
z out of the printed face towards the viewer; ``tvec`` is the marker centre in camera
coordinates (x right, y down, z forward), in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from rovi.errors import VisionError

APRILTAG_DICTS = {
    "tag36h11": cv2.aruco.DICT_APRILTAG_36h11,
    "tag36h10": cv2.aruco.DICT_APRILTAG_36h10,
    "tag25h9": cv2.aruco.DICT_APRILTAG_25h9,
    "tag16h5": cv2.aruco.DICT_APRILTAG_16h5,
}


@dataclass(frozen=True, slots=True)
class Camera:
    """Pinhole intrinsics in pixels, no distortion."""

    width: int = 640
    height: int = 480
    fx: float = 600.0
    fy: float = 600.0
    cx: float = 319.5
    cy: float = 239.5

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)

    def scaled(self, s: int) -> "Camera":
        # Pixel u of the small image covers big pixels s*u .. s*u+s-1, centred at s*u+(s-1)/2.
        return Camera(self.width * s, self.height * s, self.fx * s, self.fy * s,
                      self.cx * s + (s - 1) / 2, self.cy * s + (s - 1) / 2)


@dataclass(frozen=True, slots=True)
class Marker:
    """A marker to draw. ``size`` is the edge of the dark symbol in metres: the outer edge of
    a tag's black border, or a QR code without its quiet zone."""

    kind: str  # "qr" or "apriltag"
    payload: str | int  # QR text, or tag id
    size: float
    rvec: tuple[float, float, float]
    tvec: tuple[float, float, float]
    family: str = "tag36h11"


@dataclass(slots=True)
class MarkerTruth:
    kind: str
    label: str
    size: float
    rvec: np.ndarray
    tvec: np.ndarray
    corners: np.ndarray  # 4x2 pixels, symbol order: top-left, top-right, bottom-right, bottom-left
    center: tuple[float, float] = field(default=(0.0, 0.0))

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.tvec))


def facing_pose(x: float, y: float, z: float, yaw_deg: float = 0.0, pitch_deg: float = 0.0,
                roll_deg: float = 0.0) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(rvec, tvec) of a marker centred at (x, y, z) facing the camera, then turned by yaw
    (about its vertical axis), pitch (about its horizontal axis) and roll (in its plane,
    counter-clockwise as the camera sees it)."""
    facing = np.diag([1.0, -1.0, -1.0])  # marker y up and z towards the camera
    tilt = _rot("y", yaw_deg) @ _rot("x", pitch_deg) @ _rot("z", roll_deg)
    rvec, _ = cv2.Rodrigues(facing @ tilt)
    return tuple(float(v) for v in rvec.ravel()), (float(x), float(y), float(z))


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def qr_bitmap(text: str, error: str = "m") -> tuple[np.ndarray, int]:
    """(bitmap with a 4-module quiet zone, 1 px per module; modules of the symbol alone)."""
    import segno

    code = segno.make_qr(text, error=error)
    rows = np.array([list(r) for r in code.matrix_iter(scale=1, border=4)], dtype=np.uint8)
    return np.where(rows > 0, 0, 255).astype(np.uint8), code.symbol_size(scale=1, border=0)[0]


def apriltag_bitmap(tag_id: int, family: str = "tag36h11", margin_cells: int = 2) -> tuple[np.ndarray, int]:
    """(bitmap with a white margin, 1 px per cell; cells across the black-bordered tag)."""
    if family not in APRILTAG_DICTS:
        raise VisionError(f"unknown tag family {family!r} (known: {', '.join(APRILTAG_DICTS)})")
    dictionary = cv2.aruco.getPredefinedDictionary(APRILTAG_DICTS[family])
    if not 0 <= tag_id < len(dictionary.bytesList):
        raise VisionError(f"{family} has ids 0..{len(dictionary.bytesList) - 1}, not {tag_id}")
    cells = dictionary.markerSize + 2
    tag = cv2.aruco.generateImageMarker(dictionary, int(tag_id), cells, borderBits=1)
    return cv2.copyMakeBorder(tag, *(margin_cells,) * 4, cv2.BORDER_CONSTANT, value=255), cells


def render(markers: list[Marker], camera: Camera = Camera(), background: int = 170,
           noise_sigma: float = 0.0, supersample: int = 4, seed: int = 0) -> tuple[np.ndarray, list[MarkerTruth]]:
    """A BGR frame with every marker drawn, and the truth for each (in the order given)."""
    big = camera.scaled(supersample)
    canvas = np.full((big.height, big.width), background, dtype=np.uint8)
    truths = []
    for marker in markers:
        bitmap, symbol_cells = _bitmap(marker)
        cell = marker.size / symbol_cells
        outer = cell * bitmap.shape[0] / 2  # half-edge of the bitmap, margins included
        half = marker.size / 2
        rvec = np.array(marker.rvec, dtype=np.float64)
        tvec = np.array(marker.tvec, dtype=np.float64)
        _warp_onto(canvas, bitmap, _project(_square(outer), rvec, tvec, big))
        corners = _project(_square(half), rvec, tvec, camera)
        centre = _project(np.zeros((1, 3)), rvec, tvec, camera)[0]
        truths.append(MarkerTruth(marker.kind, str(marker.payload), marker.size, rvec, tvec, corners,
                                  (float(centre[0]), float(centre[1]))))
    frame = cv2.resize(canvas, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
    if noise_sigma > 0:
        rng = np.random.default_rng(seed)
        frame = np.clip(frame + rng.normal(0, noise_sigma, frame.shape), 0, 255).astype(np.uint8)
    return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR), truths


def _bitmap(marker: Marker) -> tuple[np.ndarray, int]:
    if marker.kind == "qr":
        return qr_bitmap(str(marker.payload))
    if marker.kind == "apriltag":
        return apriltag_bitmap(int(marker.payload), marker.family)
    raise VisionError(f"unknown marker kind {marker.kind!r} (known: qr, apriltag)")


def _square(half: float) -> np.ndarray:
    """Object points, top-left, top-right, bottom-right, bottom-left, in the marker frame (y up)."""
    return np.array([[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]], dtype=np.float64)


def _project(points: np.ndarray, rvec: np.ndarray, tvec: np.ndarray, camera: Camera) -> np.ndarray:
    cam = (cv2.Rodrigues(rvec)[0] @ points.T).T + tvec
    if np.any(cam[:, 2] <= 0):
        raise VisionError("marker is behind the camera")
    image, _ = cv2.projectPoints(points, rvec, tvec, camera.matrix(), np.zeros(5))
    return image.reshape(-1, 2)


def _warp_onto(canvas: np.ndarray, bitmap: np.ndarray, quad: np.ndarray) -> None:
    n = bitmap.shape[0]
    # Bitmap pixel i covers [i, i+1): its outer corners are 0 and n in edge coordinates,
    # -0.5 and n-0.5 in OpenCV's pixel-centre coordinates.
    src = np.array([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]], dtype=np.float32)
    h = cv2.getPerspectiveTransform(src, quad.astype(np.float32))
    size = (canvas.shape[1], canvas.shape[0])
    warped = cv2.warpPerspective(bitmap, h, size, flags=cv2.INTER_NEAREST, borderValue=0)
    mask = cv2.warpPerspective(np.full_like(bitmap, 255), h, size, flags=cv2.INTER_NEAREST, borderValue=0)
    canvas[mask > 0] = warped[mask > 0]
