"""Shapes: contours of colour masks classed as triangle, quadrilateral, pentagon, hexagon or circle.

Config (``detectors.shapes``)::

    shapes:
      thresholds: lab.yaml
      colors: [red, green, blue, yellow]
      size: []                 # processing size, [] = full frame (corners stay sharp)
      blur: 3
      open: 3
      min_area: 400            # full-frame px^2
      epsilon: 0.03            # approxPolyDP tolerance (fraction of the hull perimeter); corners
                               # rounded by blur and opening need the 3 %
      circle_fill: 0.88        # area / enclosing-circle area at or above which a blob is a circle

A disc fills its enclosing circle (ratio ~1); a hexagon fills 0.83, a pentagon 0.76, a
square 0.64 and a triangle 0.41 of it, so the fill ratio separates circles from polygons
before the vertex count of the simplified contour names the polygon. Anything else is
``polygon`` with its vertex count in ``sides``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from rovi.vision import masks
from rovi.config.fields import opt
from rovi.vision.base import ColorParams, Detection, as_bgr, register, size_field
from rovi.vision.color import DRAW_BGR

NAMES = {3: "triangle", 4: "quadrilateral", 5: "pentagon", 6: "hexagon"}


@dataclass(slots=True)
class ShapeDetection(Detection):
    color: str = ""
    sides: int = 0  # 0 for a circle
    area: float = 0.0
    fill: float = 0.0  # area / enclosing circle area
    vertices: list[tuple[float, float]] = field(default_factory=list)


def classify(contour: np.ndarray, epsilon: float, circle_fill: float) -> tuple[str, int, float, np.ndarray]:
    """(label, sides, fill ratio, simplified vertices) of one contour."""
    area = cv2.contourArea(contour)
    _, radius = cv2.minEnclosingCircle(contour)
    fill = area / (math.pi * radius * radius) if radius else 0.0
    hull = cv2.convexHull(contour)  # dents from noise would add vertices
    approx = cv2.approxPolyDP(hull, epsilon * cv2.arcLength(hull, True), True).reshape(-1, 2)
    if fill >= circle_fill:
        return "circle", 0, fill, approx
    return NAMES.get(len(approx), "polygon"), len(approx), fill, approx


@register
class ShapesDetector(masks.ColorBased):
    name = "shapes"

    @dataclass
    class Params(ColorParams):
        colors: list[str] = opt(factory=lambda: ["red", "green", "blue", "yellow"])
        size: list[int] | None = size_field([])
        min_area: float = opt(400.0, lo=0.0, doc="full-frame px^2")
        epsilon: float = opt(0.03, lo=1e-3, hi=0.5, doc="approxPolyDP tolerance, fraction of the hull perimeter")
        circle_fill: float = opt(0.88, lo=1e-3, hi=1.0, doc="area / enclosing-circle area at or above which a blob is a circle")

    def setup(self, ranges) -> None:
        p = self.params
        self.masks = masks.ColorMasks(ranges, masks.check_size(p.size, ""), p.blur, p.open)
        self.classifier = self.masks.classifier

    def detect(self, frame: np.ndarray) -> list[ShapeDetection]:
        p = self.params
        small, boxes = self.masks.regions(self.colour_frame(frame))
        sx, sy = small.scale_x, small.scale_y
        found = []
        for name, (box, x0, y0) in boxes.items():
            if box.size == 0:
                continue
            for c in cv2.findContours(box, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE, offset=(x0, y0))[0]:
                area = cv2.contourArea(c) * sx * sy
                if area <= p.min_area:
                    continue
                label, sides, fill, approx = classify(c, p.epsilon, p.circle_fill)
                m = cv2.moments(c)
                x, y, w, h = cv2.boundingRect(c)
                center = (m["m10"] / m["m00"] * sx, m["m01"] / m["m00"] * sy)
                found.append(ShapeDetection(
                    self.name, label, center, (round(x * sx), round(y * sy), round(w * sx), round(h * sy)),
                    color=name, sides=sides, area=area, fill=fill,
                    vertices=[(float(vx * sx), float(vy * sy)) for vx, vy in approx]))
        return found

    def draw(self, frame: np.ndarray, detections: list[Detection]) -> np.ndarray:
        out = as_bgr(frame).copy()
        for d in detections:
            if isinstance(d, ShapeDetection) and d.center:
                color = DRAW_BGR.get(d.color, (255, 0, 255))
                pts = np.round(np.array(d.vertices)).astype(np.int32)
                cv2.polylines(out, [pts], True, color, 2)
                cv2.putText(out, d.label, (round(d.center[0]) - 30, round(d.center[1])), cv2.FONT_HERSHEY_SIMPLEX,
                            0.5, (255, 255, 255), 1, cv2.LINE_AA)
        return out
