"""``rovi replay --export DIR``: annotated frames, a video of them, and a plot of the run over time.

Frames are the recorded images with each detector's own ``draw()`` over its re-run detections
(``frames/NNNNNN.jpg``, the tick index in the name); ``replay.mp4`` is the same frames when OpenCV's
VideoWriter can write MP4 here; ``replay.png`` has three panels against the recording's ``t``: the
pose, the speeds (recorded and replayed twist), and which behaviour drove each tick (recorded above,
replayed below each row's line) with the diverging ticks marked in red. Drawn with OpenCV, as the
world's top-down plot is, so export needs nothing beyond what rovi already depends on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from rovi.errors import ConfigError
from rovi.vision.base import Detection, Detector

WIDTH, PANEL_H, MARGIN_L, MARGIN_R, GAP = 1100, 230, 70, 150, 40
BLACK, GREY, WHITE, RED = (0, 0, 0), (200, 200, 200), (255, 255, 255), (0, 0, 220)
COLOURS = ((200, 90, 20), (0, 140, 255), (40, 160, 40), (160, 0, 160), (0, 0, 200), (120, 120, 0))


@dataclass
class Series:
    """What the plot needs per tick (appended by ``Exporter.tick``)."""

    t: list[float] = field(default_factory=list)
    pose: list[tuple[float, float, float] | None] = field(default_factory=list)
    recorded_twist: list[tuple[float, float, float] | None] = field(default_factory=list)
    replayed_twist: list[tuple[float, float, float]] = field(default_factory=list)
    recorded_source: list[str] = field(default_factory=list)
    replayed_source: list[str] = field(default_factory=list)
    diverged: list[bool] = field(default_factory=list)


def annotate(image: np.ndarray, detectors: list[Detector], detections: list[Detection]) -> np.ndarray:
    """The image with each detector's own drawing of its detections, chained as ``rovi detect`` does."""
    drawn = image
    for det in detectors:
        found = [d for d in detections if d.detector == det.name]
        if found:
            drawn = det.draw(drawn, found)
    return drawn


class Exporter:
    def __init__(self, folder: str | Path, detectors: list[Detector], fps: float = 15.0, video: bool = True):
        self.folder = Path(folder)
        self.frames_dir = self.folder / "frames"
        try:
            self.frames_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"--export {folder}: cannot create it: {exc.strerror}") from exc
        self.detectors = detectors
        self.fps = fps
        self.want_video = video
        self.series = Series()
        self.frames = 0
        self._writer: cv2.VideoWriter | None = None
        self._size: tuple[int, int] | None = None
        self.video_path: Path | None = None
        self.video_note = ""

    def frame(self, index: int, image: np.ndarray, detections: list[Detection], caption: str = "",
              diverged: bool = False) -> None:
        drawn = annotate(image, self.detectors, detections)
        if caption:  # the tick and its decision along the bottom edge, red where the replay diverged
            drawn = drawn.copy() if drawn is image else drawn
            h, w = drawn.shape[:2]
            scale = max(0.4, w / 1280)
            cv2.rectangle(drawn, (0, h - int(round(34 * scale))), (w, h), BLACK, -1)
            cv2.putText(drawn, caption, (4, h - int(round(10 * scale))), cv2.FONT_HERSHEY_SIMPLEX, scale,
                        RED if diverged else WHITE, 1, cv2.LINE_AA)
        cv2.imwrite(str(self.frames_dir / f"{index:06d}.jpg"), drawn, [cv2.IMWRITE_JPEG_QUALITY, 90])
        self.frames += 1
        if self.want_video:
            self._video(drawn)

    def _video(self, drawn: np.ndarray) -> None:
        h, w = drawn.shape[:2]
        if self._writer is None and not self.video_note:
            path = self.folder / "replay.mp4"
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h))
            if not writer.isOpened():
                self.video_note = "OpenCV cannot write MP4 here: no video"
                return
            self._writer, self._size, self.video_path = writer, (w, h), path
        if self._writer is not None:
            # a video has one size: a frame of another (camera resolution changed) is fitted to it
            self._writer.write(drawn if (w, h) == self._size else cv2.resize(drawn, self._size))

    def tick(self, t: float, pose: tuple[float, float, float] | None, recorded_twist, replayed_twist,
             recorded_source: str, replayed_source: str, diverged: bool) -> None:
        s = self.series
        s.t.append(t)
        s.pose.append(pose)
        s.recorded_twist.append(recorded_twist)
        s.replayed_twist.append(replayed_twist)
        s.recorded_source.append(recorded_source)
        s.replayed_source.append(replayed_source)
        s.diverged.append(diverged)

    def close(self) -> dict[str, str | int | None]:
        if self._writer is not None:
            self._writer.release()
        plot = self.folder / "replay.png"
        if not cv2.imwrite(str(plot), draw_plot(self.series)):
            raise ConfigError(f"--export {self.folder}: cannot write {plot}")
        return {"frames": self.frames, "frames_dir": str(self.frames_dir),
                "video": str(self.video_path) if self.video_path else None, "plot": str(plot),
                **({"video_note": self.video_note} if self.video_note else {})}


def _x_of(t0: float, t1: float):
    span = max(t1 - t0, 1e-6)
    return lambda t: int(round(MARGIN_L + (t - t0) / span * (WIDTH - MARGIN_L - MARGIN_R)))


def _axes(img: np.ndarray, top: int, title: str, lo: float, hi: float, t0: float, t1: float) -> None:
    left, right, bottom = MARGIN_L, WIDTH - MARGIN_R, top + PANEL_H
    cv2.rectangle(img, (left, top), (right, bottom), BLACK, 1)
    cv2.putText(img, title, (left, top - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, BLACK, 1, cv2.LINE_AA)
    for frac in (0.0, 0.5, 1.0):
        y = int(round(bottom - frac * PANEL_H))
        cv2.line(img, (left, y), (right, y), GREY, 1)
        cv2.putText(img, f"{lo + frac * (hi - lo):.2f}", (4, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, BLACK, 1,
                    cv2.LINE_AA)
    x_of = _x_of(t0, t1)
    for frac in (0.0, 0.25, 0.5, 0.75, 1.0):
        t = t0 + frac * (t1 - t0)
        cv2.putText(img, f"{t - t0:.1f}s", (x_of(t) - 14, bottom + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.4, BLACK, 1,
                    cv2.LINE_AA)


def _line_panel(img: np.ndarray, top: int, title: str, t: list[float], lines: list[tuple[str, list]]) -> None:
    values = [v for _, ys in lines for v in ys if v is not None and math.isfinite(v)]
    lo, hi = (min(values), max(values)) if values else (-1.0, 1.0)
    if hi - lo < 1e-6:
        lo, hi = lo - 0.5, hi + 0.5
    t0, t1 = (t[0], t[-1]) if t else (0.0, 1.0)
    _axes(img, top, title, lo, hi, t0, t1)
    x_of = _x_of(t0, t1)
    for n, (label, ys) in enumerate(lines):
        colour = COLOURS[n % len(COLOURS)]
        pts = [(x_of(tt), int(round(top + PANEL_H - (y - lo) / (hi - lo) * PANEL_H)))
               for tt, y in zip(t, ys) if y is not None and math.isfinite(y)]
        if len(pts) > 1:  # recorded lines wide, replayed ones thin on top: both show where they agree
            width = 3 if label.endswith(" rec") else 1
            cv2.polylines(img, [np.array(pts, np.int32)], False, colour, width, cv2.LINE_AA)
        ly = top + 14 + 16 * n
        cv2.line(img, (WIDTH - MARGIN_R + 8, ly - 4), (WIDTH - MARGIN_R + 24, ly - 4), colour, 2)
        cv2.putText(img, label, (WIDTH - MARGIN_R + 28, ly), cv2.FONT_HERSHEY_SIMPLEX, 0.4, BLACK, 1, cv2.LINE_AA)


def _source_panel(img: np.ndarray, top: int, s: Series) -> None:
    sources = sorted(set(s.recorded_source) | set(s.replayed_source), key=lambda n: (n == "none", n))
    t0, t1 = (s.t[0], s.t[-1]) if s.t else (0.0, 1.0)
    left, right, bottom = MARGIN_L, WIDTH - MARGIN_R, top + PANEL_H
    cv2.rectangle(img, (left, top), (right, bottom), BLACK, 1)
    cv2.putText(img, "decision: behaviour that drove (upper half recorded, lower replayed; red: diverged)",
                (left, top - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, BLACK, 1, cv2.LINE_AA)
    x_of = _x_of(t0, t1)
    row_h = PANEL_H / max(len(sources), 1)
    rows = {name: top + row_h * i for i, name in enumerate(sources)}
    for i, name in enumerate(sources):
        y = int(round(rows[name] + row_h / 2))
        cv2.line(img, (left, y), (right, y), GREY, 1)
        cv2.putText(img, name[:18], (right + 6, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, COLOURS[i % len(COLOURS)], 1,
                    cv2.LINE_AA)
    colour_of = {name: COLOURS[i % len(COLOURS)] for i, name in enumerate(sources)}
    for k, tt in enumerate(s.t):
        x = x_of(tt)
        x2 = x_of(s.t[k + 1]) if k + 1 < len(s.t) else x + 1
        rec, rep = s.recorded_source[k], s.replayed_source[k]
        y = rows[rec]
        cv2.rectangle(img, (x, int(y + 2)), (max(x2 - 1, x), int(y + row_h / 2 - 1)), colour_of[rec], -1)
        y = rows[rep]
        cv2.rectangle(img, (x, int(y + row_h / 2 + 1)), (max(x2 - 1, x), int(y + row_h - 2)), colour_of[rep], -1)
        if s.diverged[k]:
            cv2.line(img, (x, bottom + 2), (x, bottom + 8), RED, 1)


def draw_plot(s: Series) -> np.ndarray:
    """Pose, speeds and decisions over the recording's time, as one BGR image."""
    height = GAP + 3 * (PANEL_H + GAP) + 10
    img = np.full((height, WIDTH, 3), WHITE, np.uint8)
    pose = s.pose
    _line_panel(img, GAP, "pose (odometry): x, y [m], theta [rad]", s.t,
                [("x", [p[0] if p else None for p in pose]), ("y", [p[1] if p else None for p in pose]),
                 ("theta", [p[2] if p else None for p in pose])])
    rec, rep = s.recorded_twist, s.replayed_twist
    _line_panel(img, GAP + PANEL_H + GAP, "speeds: vx [m/s], omega [rad/s]", s.t,
                [("vx rec", [w[0] if w else None for w in rec]), ("omega rec", [w[2] if w else None for w in rec]),
                 ("vx replay", [w[0] for w in rep]), ("omega replay", [w[2] for w in rep])])
    _source_panel(img, GAP + 2 * (PANEL_H + GAP), s)
    return img
