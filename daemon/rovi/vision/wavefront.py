"""Small Wavefront ``.obj`` models drawn on a pose: the AR overlay of the AprilTag detector.

Only geometry is read (``v`` and ``f`` lines; ``f`` may carry ``v/vt/vn`` and negative
indices); materials, normals and texture coordinates are ignored. The model is fitted to the
tag: centred on it, its base on the tag's plane, its larger horizontal extent one tag edge,
its +z out of the tag. Faces are filled far to near (painter's order) with flat shading.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rovi.errors import ConfigError

MAX_FACES = 5000  # a per-frame overlay: keep models small


@dataclass(frozen=True, slots=True)
class Mesh:
    vertices: np.ndarray  # (N, 3)
    faces: tuple[tuple[int, ...], ...]  # vertex indices, 0-based, 3 or more each

    def fitted(self, size: float) -> "Mesh":
        """The model centred on the origin in x, y, standing on z = 0, ``size`` across."""
        v = self.vertices
        lo, hi = v.min(axis=0), v.max(axis=0)
        extent = float(max(hi[0] - lo[0], hi[1] - lo[1])) or 1.0
        centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
        return Mesh((v - centre) * (size / extent), self.faces)


def load_obj(path: str | Path) -> Mesh:
    """A ``.obj`` file's vertices and faces; ConfigError ``file:line: obj: problem`` when it is not one."""
    try:
        lines = Path(path).read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        raise ConfigError(f"{path}:1: obj: cannot read: {exc.strerror or exc}") from exc
    vertices: list[tuple[float, float, float]] = []
    faces: list[tuple[int, ...]] = []
    for number, line in enumerate(lines, 1):
        parts = line.split("#", 1)[0].split()
        if not parts:
            continue
        try:
            if parts[0] == "v":
                x, y, z = (float(p) for p in parts[1:4])
                vertices.append((x, y, z))
            elif parts[0] == "f":
                face = tuple(_index(p, len(vertices)) for p in parts[1:])
                if len(face) < 3:
                    raise ValueError("a face needs 3 or more vertices")
                faces.append(face)
        except ValueError as exc:
            raise ConfigError(f"{path}:{number}: obj: {exc}") from None
    if not faces:
        raise ConfigError(f"{path}:1: obj: no faces (f lines)")
    if len(faces) > MAX_FACES:
        raise ConfigError(f"{path}:1: obj: {len(faces)} faces, more than the {MAX_FACES} an overlay draws")
    return Mesh(np.array(vertices, dtype=np.float64), tuple(faces))


def _index(token: str, count: int) -> int:
    raw = int(token.split("/")[0])  # ValueError on junk, reported with its line
    index = raw - 1 if raw > 0 else count + raw
    if raw == 0 or not 0 <= index < count:
        raise ValueError(f"vertex {raw} is not defined yet ({count} so far)")
    return index


def draw_mesh(out: np.ndarray, mesh: Mesh, rvec: np.ndarray, tvec: np.ndarray, camera: np.ndarray,
              dist: np.ndarray, colour: tuple[int, int, int] = (60, 170, 255), edge: int = 1) -> None:
    """Draw ``mesh`` (already in the pose's frame and units) onto ``out`` in place, its edges ``edge`` px wide."""
    rotation, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))
    in_camera = mesh.vertices @ rotation.T + np.asarray(tvec, dtype=np.float64).reshape(1, 3)
    if np.any(in_camera[:, 2] <= 1e-6):
        return  # part of the model behind the lens: projecting it would fold it across the image
    pixels, _ = cv2.projectPoints(mesh.vertices, rvec, tvec, camera, dist)
    pixels = pixels.reshape(-1, 2)
    order = sorted(range(len(mesh.faces)), key=lambda i: -float(in_camera[list(mesh.faces[i]), 2].mean()))
    base = np.array(colour, dtype=np.float64)
    for i in order:
        face = list(mesh.faces[i])
        p = in_camera[face]
        normal = np.cross(p[1] - p[0], p[2] - p[0])
        norm = np.linalg.norm(normal)
        # Flat shading by the angle to the line of sight, so the faces read as a solid.
        light = 0.35 + 0.65 * (abs(float(normal @ p.mean(axis=0))) / (norm * np.linalg.norm(p.mean(axis=0)))
                                if norm > 0 else 0.0)
        poly = np.round(pixels[face] * 16).astype(np.int32)  # 4 fractional bits
        cv2.fillPoly(out, [poly], tuple(float(c) for c in base * light), cv2.LINE_AA, 4)
        cv2.polylines(out, [poly], True, (40, 40, 40), edge, cv2.LINE_AA, 4)
