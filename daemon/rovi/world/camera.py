"""The simulated camera: where it is in the world and how a world point lands in the image.

Frames: world (x, y on the floor, z up), robot (x forward, y left, z up, at the robot's centre on
the floor), camera (OpenCV: x right, y down, z along the optical axis). Intrinsics are
``rovi.vision.scene_markers.Camera`` (pinhole, no distortion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from rovi.errors import ConfigError
from rovi.vision.scene_markers import Camera
from rovi.world.config import CameraMount


@dataclass(frozen=True, slots=True)
class CameraPose:
    """``rotation`` maps world vectors into the camera frame; ``center`` is the lens in the world."""

    rotation: np.ndarray  # 3x3, world -> camera
    center: np.ndarray  # 3, world

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) world points -> (N, 3) camera-frame points."""
        return (np.asarray(points, dtype=np.float64) - self.center) @ self.rotation.T


def intrinsics(width: int, height: int, mount: CameraMount) -> Camera:
    if mount.calibration:
        return _load_calibration(mount.calibration, width, height)
    f = (width / 2) / math.tan(math.radians(mount.hfov_deg) / 2)
    return Camera(width, height, f, f, (width - 1) / 2, (height - 1) / 2)


def _load_calibration(path: str, width: int, height: int) -> Camera:
    try:
        data = yaml.safe_load(Path(path).read_text())
        if "camera_matrix" in data:
            k = np.asarray(data["camera_matrix"], dtype=float).reshape(3, 3)
            fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
        else:
            fx, fy, cx, cy = (float(data[k]) for k in ("fx", "fy", "cx", "cy"))
        scale = width / float(data.get("width", width))
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}:1: calibration: needs fx, fy, cx, cy or camera_matrix ({exc})") from exc
    return Camera(width, height, fx * scale, fy * scale, cx * scale, cy * scale)


def look(yaw: float, pitch: float) -> np.ndarray:
    """World -> camera rotation for an optical axis at heading ``yaw`` (rad, CCW from +x), ``pitch`` down."""
    cp, sp, cy, sy = math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    forward = np.array([cy * cp, sy * cp, -sp])
    right = np.array([sy, -cy, 0.0])
    down = np.cross(forward, right)
    return np.stack([right, down, forward])


def camera_pose(x: float, y: float, theta: float, mount: CameraMount, pan: float = 0.0, tilt: float = 0.0) -> CameraPose:
    """The camera of a robot at (x, y, theta); ``pan`` (left +) and ``tilt`` (down +) from a pan-tilt mount, rad."""
    c, s = math.cos(theta), math.sin(theta)
    center = np.array([x + c * mount.x - s * mount.y, y + s * mount.x + c * mount.y, mount.z])
    return CameraPose(look(theta + math.radians(mount.yaw_deg) + pan, math.radians(mount.tilt_deg) + tilt), center)


def project(points: np.ndarray, pose: CameraPose, cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) world points -> (N, 2) pixels and (N,) depths; a depth <= 0 is behind the camera."""
    pc = pose.to_camera(points)
    z = pc[:, 2]
    safe = np.where(np.abs(z) < 1e-9, 1e-9, z)
    uv = np.stack([cam.fx * pc[:, 0] / safe + cam.cx, cam.fy * pc[:, 1] / safe + cam.cy], axis=1)
    return uv, z
