"""Dead reckoning from wheel encoder counts through the configured kinematics."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rovi.motion.kinematics import Kinematics


@dataclass(frozen=True, slots=True)
class Pose:
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0


class Odometry:
    def __init__(self, kinematics: Kinematics):
        self.kinematics = kinematics
        robot = kinematics.robot
        self._metres_per_tick = 2 * math.pi * robot.wheel_radius_m / robot.ticks_per_rev
        self._last: tuple[int, ...] | None = None
        self.pose = Pose()
        self.distance_m = 0.0

    def reset(self) -> None:
        self._last = None
        self.pose = Pose()
        self.distance_m = 0.0

    def update(self, counts: tuple[int, ...], steer_rad: float | None = None) -> Pose:
        """Advance the pose by the counts' change since the previous call (the first call only anchors)."""
        if self._last is None or len(self._last) != len(counts):
            self._last = tuple(counts)
            return self.pose
        deltas = tuple((c - p) * self._metres_per_tick for c, p in zip(counts, self._last))
        self._last = tuple(counts)
        step = self.kinematics.forward(deltas, steer_rad)
        mid = self.pose.theta + step.omega / 2  # midpoint heading: exact for constant-curvature steps
        cos, sin = math.cos(mid), math.sin(mid)
        self.pose = Pose(self.pose.x + step.vx * cos - step.vy * sin,
                         self.pose.y + step.vx * sin + step.vy * cos,
                         math.atan2(math.sin(self.pose.theta + step.omega), math.cos(self.pose.theta + step.omega)))
        self.distance_m += math.hypot(step.vx, step.vy)
        return self.pose
