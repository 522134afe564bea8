"""Balls on real-looking floors: the scenes the colour defaults are measured on.

``scene.render`` draws flat colours on a flat background. A camera on a robot sees a grey,
textured floor under uneven light, through JPEG: near-neutral pixels everywhere whose chroma
wanders a few levels, which is where a loose threshold finds false blobs. ``floor_scene`` draws
that (texture, a brightness gradient in a random direction, sensor noise, JPEG q85) with 1-3
balls of 18-60 px radius in red, green, blue or yellow, each in one of several paints (a
saturated sRGB blue among them), shaded from above. The ground truth is the geometry drawn,
not anything a detector computed.

``score`` runs a detector over such scenes and counts, per ball, whether a blob of its colour
has its centre within ``tolerance`` px, and how many blobs match no ball.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

SIZE = (640, 480)
# a few paints per colour name, BGR: the palette's, deeper and lighter ones, and sRGB primaries
PAINTS: dict[str, tuple[tuple[int, int, int], ...]] = {
    "red": ((40, 40, 210), (30, 30, 170), (70, 60, 220), (0, 0, 200)),
    "green": ((60, 170, 40), (40, 130, 20), (90, 180, 70), (0, 160, 0)),
    "blue": ((190, 110, 30), (200, 60, 0), (160, 80, 20), (230, 120, 40)),
    "yellow": ((30, 200, 220), (40, 190, 210), (20, 215, 235), (60, 210, 230)),
}
COLORS = tuple(PAINTS)


@dataclass(frozen=True)
class BallTruth:
    color: str
    center: tuple[float, float]
    radius: float


def floor_scene(rng: np.random.Generator, size: tuple[int, int] = SIZE, noise: float = 4.0,
                quality: int = 85) -> tuple[np.ndarray, list[BallTruth]]:
    """One JPEG-decoded BGR frame of 1-3 balls on a grey floor, and where the balls are."""
    w, h = size
    grey = float(rng.uniform(80, 170))
    speckle = rng.normal(0.0, 9.0, (h // 4 + 1, w // 4 + 1)).astype(np.float32)
    texture = cv2.resize(cv2.GaussianBlur(speckle, (3, 3), 0), (w, h), interpolation=cv2.INTER_LINEAR)[:h, :w]
    # a cast of a few levels: grey floors under an auto white balance are not neutral either
    cast = rng.uniform(-10, 10, 3).astype(np.float32)
    image = np.empty((h, w, 3), np.float32)
    for c in range(3):
        image[:, :, c] = grey + cast[c] + texture
    truths: list[BallTruth] = []
    for _ in range(int(rng.integers(1, 4))):
        for _attempt in range(50):
            r = float(rng.uniform(18, 60))
            x, y = float(rng.uniform(r + 2, w - r - 2)), float(rng.uniform(r + 2, h - r - 2))
            if all(math.dist((x, y), t.center) > r + t.radius + 8 for t in truths):
                break
        else:
            continue
        name = COLORS[int(rng.integers(len(COLORS)))]
        paint = np.array(PAINTS[name][int(rng.integers(len(PAINTS[name])))], np.float32)
        _ball(image, (x, y), r, paint)
        truths.append(BallTruth(name, (x, y), r))
    angle = rng.uniform(0, 2 * math.pi)
    slope = float(rng.uniform(0.1, 0.25))
    xs = (np.arange(w, dtype=np.float32) - w / 2) * np.float32(math.cos(angle) * slope / (w / 2))
    ys = (np.arange(h, dtype=np.float32) - h / 2) * np.float32(math.sin(angle) * slope / (w / 2))
    gain = np.float32(rng.uniform(0.85, 1.05)) + ys[:, None] + xs[None, :]  # about 0.6-1.3 across
    image *= gain[:, :, None]
    grain = np.empty(image.shape, np.float32)
    cv2.setRNGSeed(int(rng.integers(1 << 31)))  # OpenCV's generator is several times faster than numpy's
    cv2.randn(grain, 0.0, float(noise))
    image += grain
    frame = cv2.convertScaleAbs(np.maximum(image, 0, out=image))
    ok, jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return cv2.imdecode(jpeg, cv2.IMREAD_COLOR), truths


def _ball(image: np.ndarray, center: tuple[float, float], r: float, paint: np.ndarray) -> None:
    """A ball lit from above: brighter at the top, darker toward the bottom edge, with an
    anti-aliased outline (drawn at 16x sub-pixel precision, blended by coverage)."""
    h, w = image.shape[:2]
    x0, y0 = max(0, int(center[0] - r - 2)), max(0, int(center[1] - r - 2))
    x1, y1 = min(w, int(center[0] + r + 3)), min(h, int(center[1] + r + 3))
    cover = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.circle(cover, (round((center[0] - x0) * 16), round((center[1] - y0) * 16)), round(r * 16), 255, -1,
               cv2.LINE_AA, 4)
    alpha = cover.astype(np.float32)[:, :, None] / 255.0
    ys = np.arange(y0, y1, dtype=np.float32)[:, None, None]
    shade = 1.1 - 0.3 * np.clip((ys - (center[1] - r)) / (2 * r), 0, 1)  # 1.1 at the top, 0.8 at the bottom
    ball = np.clip(paint[None, None, :] * shade, 0, 255)
    roi = image[y0:y1, x0:x1]
    roi[:] = roi * (1 - alpha) + ball * alpha


def default_detector():
    """The colour detector with its default parameters, looking for all four colours."""
    from rovi.vision.color import ColorDetector

    return ColorDetector(ColorDetector.Params(colors=list(COLORS)))


def score(detector, count: int = 100, seed: int = 12, tolerance: float = 3.0) -> dict[str, Any]:
    """Figures of ``detector`` (its detections carry ``color`` and ``center``) on ``count``
    floor scenes, each a picture of its own: the share of balls found within ``tolerance`` px,
    per colour and overall, and blobs that match no ball per image."""
    rng = np.random.default_rng(seed)
    found = {c: [0, 0] for c in COLORS}
    false = worst = 0
    for _ in range(count):
        frame, truths = floor_scene(rng)
        detector.reset()
        blobs = [d for d in detector.detect(frame) if getattr(d, "kind", "blob") == "blob" and getattr(d, "color", None)]
        used: set[int] = set()
        for t in truths:
            found[t.color][1] += 1
            near = [(math.dist(b.center, t.center), i) for i, b in enumerate(blobs)
                    if b.color == t.color and i not in used]
            best = min(near, default=None)
            if best is not None and best[0] <= max(tolerance, 0.0):
                found[t.color][0] += 1
                used.add(best[1])
            elif best is not None and best[0] <= t.radius:
                used.add(best[1])  # the ball was seen, off-centre: a miss, not also a false blob
                worst = max(worst, best[0])
        false += len(blobs) - len(used)
    balls = sum(n for _, n in found.values())
    return {
        "thresholds": getattr(detector.params, "thresholds", None),
        "images": count,
        "balls": balls,
        "found_within_px": tolerance,
        "found": round(sum(k for k, _ in found.values()) / max(1, balls), 4),
        "found_by_color": {c: round(k / n, 4) if n else None for c, (k, n) in found.items()},
        "false_blobs_per_image": round(false / count, 4),
        "worst_miss_px": round(worst, 2),
    }
