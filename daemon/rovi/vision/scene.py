"""Synthetic scenes with known ground truth, for tests, benchmarks and the synthetic camera.

A :class:`Scene` is a background plus objects (balls, regular polygons, line tracks, traffic
lights) and the camera's imperfections (lighting gain, blur, sensor noise). ``render`` draws
it with sub-pixel anti-aliased edges and returns the frame with one :class:`Truth` per object.
The same scene and seed always give the same frame.

    frame, truth = render(Scene([Ball((320, 240), 40, "red")], noise=4), (640, 480), rng=1)

Colours are names from :data:`PALETTE` (chosen to sit inside the shipped LAB and HSV seed
thresholds across gains 0.6-1.4) or BGR triples.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from statistics import NormalDist
from typing import Iterator, Union

import cv2
import numpy as np

BGR = tuple[int, int, int]
PALETTE: dict[str, BGR] = {
    "red": (40, 40, 210),
    "green": (60, 170, 40),
    "blue": (190, 110, 30),
    "yellow": (30, 200, 220),
    "black": (25, 25, 25),
    "white": (235, 235, 235),
    "grey": (150, 150, 150),
}
SHAPE_NAMES = {3: "triangle", 4: "quadrilateral", 5: "pentagon", 6: "hexagon"}
LAMPS = ("red", "yellow", "green")
_SHIFT = 4  # fixed-point bits for sub-pixel drawing
_ONE = 1 << _SHIFT


def bgr(color: str | BGR) -> BGR:
    return PALETTE[color] if isinstance(color, str) else tuple(int(c) for c in color)  # type: ignore[return-value]


@dataclass(frozen=True)
class Ball:
    center: tuple[float, float]
    radius: float
    color: str | BGR = "red"


@dataclass(frozen=True)
class Polygon:
    """A regular polygon (``sides`` 3-6) or a disc (``sides`` 0), circumradius ``radius``."""

    center: tuple[float, float]
    radius: float
    sides: int
    color: str | BGR = "blue"
    rotation_deg: float = 0.0

    @property
    def label(self) -> str:
        return SHAPE_NAMES.get(self.sides, "circle")

    def vertices(self) -> np.ndarray:
        angles = np.radians(self.rotation_deg - 90 + np.arange(self.sides) * 360 / self.sides)
        return np.stack([self.center[0] + self.radius * np.cos(angles),
                         self.center[1] + self.radius * np.sin(angles)], axis=1)


@dataclass(frozen=True)
class LineTrack:
    """A straight track of ``width`` px entering at the bottom at ``x_bottom`` (None: the
    centre), leaning ``angle_deg`` from vertical (positive: the far end is to the right)."""

    angle_deg: float
    x_bottom: float | None = None
    width: float = 30.0
    color: str | BGR = "black"

    def x_at(self, y: float, size: tuple[int, int]) -> float:
        """The track's centre x at image row ``y``."""
        w, h = size
        x0 = w / 2 if self.x_bottom is None else self.x_bottom
        return x0 + (h - y) * math.tan(math.radians(self.angle_deg))


@dataclass(frozen=True)
class TrafficLight:
    """A dark housing with red, yellow and green lamps top to bottom; ``state`` is the lit
    one (or ``off``)."""

    center: tuple[float, float]
    state: str = "red"
    lamp_radius: float = 18.0

    def lamp_center(self, lamp: str) -> tuple[float, float]:
        return self.center[0], self.center[1] + (LAMPS.index(lamp) - 1) * 2.5 * self.lamp_radius

    def housing(self) -> tuple[float, float, float, float]:
        r = self.lamp_radius
        return self.center[0] - 1.6 * r, self.center[1] - 4.1 * r, 3.2 * r, 8.2 * r


SceneObject = Union[Ball, Polygon, LineTrack, TrafficLight]


@dataclass(frozen=True)
class Scene:
    objects: list[SceneObject] = field(default_factory=list)
    background: str | BGR = "grey"
    gain: float = 1.0  # lighting: every pixel times gain
    blur: int = 0  # Gaussian kernel size of the optics (0: sharp)
    noise: float = 0.0  # sensor noise, standard deviation in grey levels


@dataclass(frozen=True)
class Truth:
    """What the generator drew: the object, its label, centre and bbox in frame pixels."""

    obj: SceneObject
    label: str
    center: tuple[float, float]
    bbox: tuple[float, float, float, float]


def render(scene: Scene, size: tuple[int, int] = (640, 480),
           rng: np.random.Generator | int | None = 0) -> tuple[np.ndarray, list[Truth]]:
    """Draw ``scene`` at ``size`` (w, h); returns the BGR frame and the truth per object."""
    w, h = size
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    frame = np.empty((h, w, 3), np.uint8)
    frame[:] = bgr(scene.background)
    truths = [_draw(frame, obj, size) for obj in scene.objects]
    if scene.blur <= 1 and scene.gain == 1.0 and scene.noise <= 0:
        return frame, truths
    image = frame.astype(np.float32)
    if scene.blur > 1:
        image = cv2.GaussianBlur(image, (scene.blur | 1, scene.blur | 1), 0)
    if scene.noise > 0:
        noise = np.take(_normal_quantiles(), rng.integers(0, 1 << 16, image.shape, dtype=np.uint16))
        image = cv2.scaleAdd(noise, float(scene.noise), image * np.float32(scene.gain))
    elif scene.gain != 1.0:
        image = image * np.float32(scene.gain)
    # rounds to nearest and saturates to 0-255 in one pass
    return cv2.convertScaleAbs(np.maximum(image, 0, out=image)), truths


@functools.lru_cache(maxsize=1)
def _normal_quantiles() -> np.ndarray:
    """Standard normal values at 65536 evenly spaced probabilities: indexing it with uniform
    16-bit integers draws Gaussian noise four times faster than ``Generator.normal``."""
    dist = NormalDist()
    return np.array([dist.inv_cdf((i + 0.5) / (1 << 16)) for i in range(1 << 16)], np.float32)


def _fixed(points) -> np.ndarray:
    return np.round(np.asarray(points, np.float64) * _ONE).astype(np.int32)


def _draw(frame: np.ndarray, obj: SceneObject, size: tuple[int, int]) -> Truth:
    if isinstance(obj, Ball):
        _disc(frame, obj.center, obj.radius, bgr(obj.color))
        x, y, r = obj.center[0], obj.center[1], obj.radius
        return Truth(obj, obj.color if isinstance(obj.color, str) else "ball", obj.center, (x - r, y - r, 2 * r, 2 * r))
    if isinstance(obj, Polygon):
        if obj.sides == 0:
            _disc(frame, obj.center, obj.radius, bgr(obj.color))
            x, y, r = obj.center[0], obj.center[1], obj.radius
            return Truth(obj, "circle", obj.center, (x - r, y - r, 2 * r, 2 * r))
        pts = obj.vertices()
        cv2.fillPoly(frame, [_fixed(pts)], bgr(obj.color), cv2.LINE_AA, _SHIFT)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return Truth(obj, obj.label, obj.center, (lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1]))
    if isinstance(obj, LineTrack):
        w, h = size
        top, bottom = -h, 2 * h  # run past the frame so the ends never show
        half = obj.width / 2 / math.cos(math.radians(obj.angle_deg))
        xt, xb = obj.x_at(top, size), obj.x_at(bottom, size)
        quad = [(xt - half, top), (xt + half, top), (xb + half, bottom), (xb - half, bottom)]
        cv2.fillPoly(frame, [_fixed(quad)], bgr(obj.color), cv2.LINE_AA, _SHIFT)
        label = obj.color if isinstance(obj.color, str) else "line"
        return Truth(obj, label, (obj.x_at(h / 2, size), h / 2), (0, 0, w, h))
    if isinstance(obj, TrafficLight):
        x, y, bw, bh = obj.housing()
        cv2.rectangle(frame, tuple(_fixed((x, y))), tuple(_fixed((x + bw, y + bh))), (35, 35, 35), -1,
                      cv2.LINE_AA, _SHIFT)
        for lamp in LAMPS:
            lit = lamp == obj.state
            color = bgr(lamp) if lit else tuple(int(c * 0.25) + 20 for c in bgr(lamp))
            _disc(frame, obj.lamp_center(lamp), obj.lamp_radius, color)
        center = obj.lamp_center(obj.state) if obj.state in LAMPS else obj.center
        return Truth(obj, obj.state, center, (x, y, bw, bh))
    raise TypeError(f"cannot draw {type(obj).__name__}")


def _disc(frame: np.ndarray, center: tuple[float, float], radius: float, color: BGR) -> None:
    cv2.circle(frame, tuple(_fixed(center)), int(round(radius * _ONE)), color, -1, cv2.LINE_AA, _SHIFT)


def moving_ball(frames: int, start: tuple[float, float] = (80, 240), velocity: tuple[float, float] = (6, 0),
                radius: float = 30, color: str | BGR = "red", base: Scene | None = None) -> Iterator[Scene]:
    """Scenes of one ball moving ``velocity`` px per frame from ``start``, bouncing off the
    edges of a 640x480 frame, over ``base``'s other objects and camera settings."""
    base = base or Scene()
    x, y = start
    vx, vy = velocity
    for _ in range(frames):
        yield replace(base, objects=[*base.objects, Ball((x, y), radius, color)])
        x, y = x + vx, y + vy
        if not radius <= x <= 640 - radius:
            vx = -vx
        if not radius <= y <= 480 - radius:
            vy = -vy
