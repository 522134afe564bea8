"""Turn toward the largest blob of one colour; propose nothing (so the robot stops) when it is gone."""

from __future__ import annotations

from dataclasses import dataclass

from rovi.config.fields import opt
from rovi.motion.behaviour import TRACKING, Behaviour, Perception, Proposal
from rovi.motion.behaviours import register
from rovi.motion.pid import Pid
from rovi.vision.base import Detection


def blob_size(d: Detection) -> float:
    """Area in pixels from whichever size field the detection carries."""
    area = getattr(d, "area", None)
    if area is not None:
        return float(area)
    radius = getattr(d, "radius", None)
    if radius is not None:
        return 3.14159 * float(radius) ** 2
    if d.bbox is not None:
        return float(d.bbox[2] * d.bbox[3])
    return 0.0


@register
class ColorTrack(Behaviour):
    name = "color_track"
    needs_detectors = ("color",)

    @dataclass
    class Params:
        color: str = opt("red", doc="detection label to follow (a colour of the color detector)")
        priority: int = opt(TRACKING, lo=0, hi=1000)
        min_area: float = opt(100.0, lo=0.0, doc="pixels; smaller blobs are ignored")
        deadband: float = opt(0.05, lo=0.0, hi=0.5, doc="centre offset (-1..1) treated as straight ahead")
        forward_mps: float = opt(0.0, lo=-5.0, hi=5.0, doc="drive toward the blob at this speed while turning")
        near_area: float = opt(0.25, lo=0.0, hi=1.0, doc="fraction of the frame: closer than this, stop driving")

    @classmethod
    def check_detectors(cls, params, detectors, ctx, path) -> None:
        section = detectors.get("color") or {}
        colors = section.get("colors", ["red", "green", "blue"]) if isinstance(section, dict) else []
        if isinstance(colors, list) and params.color not in colors:
            ctx.problem(path + ("color",), f"{params.color!r} is not among detectors.color.colors {colors}")

    def __init__(self, params, env):
        super().__init__(params, env)
        self.pid = Pid(env.pid.heading)
        self._last_t: float | None = None

    def reset(self) -> None:
        self.pid.reset()
        self._last_t = None

    def propose(self, p: Perception) -> Proposal | None:
        blobs = [d for d in p.by("color", self.params.color)
                 if getattr(d, "kind", "blob") == "blob" and d.center is not None and blob_size(d) >= self.params.min_area]
        if not p.vision_ok or not blobs or p.frame_size is None:
            self.reset()
            return None
        target = max(blobs, key=blob_size)
        width, height = p.frame_size
        error = (target.center[0] - width / 2) / (width / 2)  # -1 left edge .. +1 right edge
        if abs(error) < self.params.deadband:
            error = 0.0
        dt = 0.05 if self._last_t is None else p.t - self._last_t
        self._last_t = p.t
        omega = -self.pid.update(error, dt)  # target on the left (error < 0) -> turn left (omega > 0)
        near = blob_size(target) >= self.params.near_area * width * height
        return Proposal(self.name, self.priority, vx=0.0 if near else self.params.forward_mps, omega=omega,
                        reason=f"{self.params.color} at {error:+.2f}")
