"""Circles: Hough transform on colour masks (the red/green/yellow circle seeds).

Config (``detectors.circles``)::

    circles:
      thresholds: lab.yaml
      colors: [red, green, yellow]
      size: [320, 240]         # processing size; results in full-frame pixels
      blur: 3
      open: 3
      min_radius: 8            # full-frame px
      max_radius: 0            # full-frame px, 0 = no limit
      min_dist: 20             # full-frame px between centres
      method: alt              # alt (HOUGH_GRADIENT_ALT, accurate on clean masks) or gradient
      param1: 300              # Canny high threshold
      param2: 0.85             # alt: circle perfectness 0-1; gradient: accumulator votes
      max_circles: 8           # per colour

The masks are smoothed before the transform so their staircase edges give clean gradients;
each circle found is then refitted (least squares) to the mask's edge points near it, which
removes the accumulator's quantisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from rovi.vision import masks
from rovi.vision.base import Detection, as_bgr, register
from rovi.vision.color import DRAW_BGR

METHODS = {"alt": cv2.HOUGH_GRADIENT_ALT, "gradient": cv2.HOUGH_GRADIENT}


@dataclass(slots=True)
class CircleDetection(Detection):
    color: str = ""
    radius: float = 0.0


@register
class CirclesDetector(masks.ColorBased):
    name = "circles"

    @dataclass
    class Params:
        thresholds: str = "lab.yaml"
        colors: list[str] = field(default_factory=lambda: ["red", "green", "yellow"])
        space: str | None = None
        size: list[int] | None = field(default_factory=lambda: [320, 240])
        blur: int = 3
        open: int = 3
        min_radius: float = 8.0
        max_radius: float = 0.0
        min_dist: float = 20.0
        method: str = "alt"
        param1: float = 300.0
        param2: float = 0.85
        max_circles: int = 8

        def __post_init__(self):
            masks.check_size(self.size, "")
            if self.method not in METHODS:
                raise ValueError(f"method: {self.method!r} is not one of {', '.join(METHODS)}")
            if self.min_radius < 0 or (self.max_radius and self.max_radius < self.min_radius):
                raise ValueError("max_radius: must be 0 (no limit) or at least min_radius")
            if self.min_dist <= 0:
                raise ValueError("min_dist: must be positive")

    def setup(self, ranges) -> None:
        p = self.params
        self.masks = masks.ColorMasks(ranges, masks.check_size(p.size, ""), p.blur, p.open)
        self.classifier = self.masks.classifier

    def detect(self, frame: np.ndarray) -> list[CircleDetection]:
        p = self.params
        small, boxes = self.masks.regions(as_bgr(frame), margin=4)
        scale = (small.scale_x + small.scale_y) / 2
        found: list[CircleDetection] = []
        for name, (box, x0, y0) in boxes.items():
            if box.size == 0 or not cv2.countNonZero(box):
                continue
            smooth = cv2.GaussianBlur(cv2.threshold(box, 0, 255, cv2.THRESH_BINARY)[1], (5, 5), 1.5)
            circles = cv2.HoughCircles(smooth, METHODS[p.method], 1.5 if p.method == "alt" else 1.2,
                                       p.min_dist / scale, param1=p.param1, param2=p.param2,
                                       minRadius=int(p.min_radius / scale), maxRadius=int(p.max_radius / scale))
            if circles is None:
                continue
            edge = np.concatenate([c.reshape(-1, 2) for c in
                                   cv2.findContours(box, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)[0]]).astype(np.float64)
            for x, y, r in circles.reshape(-1, 3)[: p.max_circles]:
                x, y, r = _refine(edge, float(x), float(y), float(r))
                cx, cy, rr = (x + x0) * small.scale_x, (y + y0) * small.scale_y, r * scale
                found.append(CircleDetection(self.name, name, (float(cx), float(cy)),
                                             (round(cx - rr), round(cy - rr), round(2 * rr), round(2 * rr)),
                                             color=name, radius=float(rr)))
        return found

    def draw(self, frame: np.ndarray, detections: list[Detection]) -> np.ndarray:
        out = as_bgr(frame).copy()
        for d in detections:
            if isinstance(d, CircleDetection) and d.center:
                color = DRAW_BGR.get(d.color, (255, 0, 255))
                cv2.circle(out, (round(d.center[0]), round(d.center[1])), round(d.radius), color, 2)
                cv2.circle(out, (round(d.center[0]), round(d.center[1])), 2, color, -1)
        return out


def _refine(edge: np.ndarray, x: float, y: float, r: float, band: float = 2.5) -> tuple[float, float, float]:
    """Least-squares circle through the edge points within ``band`` px of the Hough circle;
    the Hough circle itself when too few points support it."""
    near = edge[np.abs(np.hypot(edge[:, 0] - x, edge[:, 1] - y) - r) <= band]
    if len(near) < 8:
        return x, y, r
    a = np.column_stack([2 * near, np.ones(len(near))])
    (cx, cy, c), *_ = np.linalg.lstsq(a, (near ** 2).sum(axis=1), rcond=None)
    radius = c + cx * cx + cy * cy
    if radius <= 0 or math.hypot(cx - x, cy - y) > band + 2:
        return x, y, r
    return float(cx), float(cy), float(math.sqrt(radius))
