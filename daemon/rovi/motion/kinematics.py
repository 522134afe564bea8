"""Body velocity <-> wheel speeds for the three drive types rovi supports.

Conventions (REP 103): x forward, y left, omega counter-clockwise (positive = turn left), metres and
radians per second. Wheel speeds are rim speeds in m/s, in the order the config's ``motor_map`` lists:
diff ``[left, right]``, mecanum ``[front_left, front_right, rear_left, rear_right]``, ackermann
``[rear_left, rear_right]`` plus a steering angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rovi.config.schema import RobotConfig


@dataclass(frozen=True, slots=True)
class Twist:
    vx: float = 0.0
    vy: float = 0.0
    omega: float = 0.0


@dataclass(frozen=True, slots=True)
class WheelCommand:
    speeds: tuple[float, ...]
    steer_rad: float | None = None  # ackermann only


class Kinematics:
    name = ""
    wheels = 0

    def __init__(self, robot: RobotConfig):
        self.robot = robot

    def inverse(self, twist: Twist) -> WheelCommand:
        raise NotImplementedError

    def forward(self, speeds: tuple[float, ...], steer_rad: float | None = None) -> Twist:
        raise NotImplementedError


class Differential(Kinematics):
    name, wheels = "diff", 2

    def inverse(self, twist: Twist) -> WheelCommand:
        half = self.robot.track_width_m / 2
        return WheelCommand((twist.vx - twist.omega * half, twist.vx + twist.omega * half))

    def forward(self, speeds, steer_rad=None) -> Twist:
        left, right = speeds
        return Twist((left + right) / 2, 0.0, (right - left) / self.robot.track_width_m)


class Mecanum(Kinematics):
    name, wheels = "mecanum", 4

    def _k(self) -> float:
        return (self.robot.track_width_m + self.robot.wheel_base_m) / 2

    def inverse(self, twist: Twist) -> WheelCommand:
        vx, vy, w, k = twist.vx, twist.vy, twist.omega, self._k()
        return WheelCommand((vx - vy - k * w, vx + vy + k * w, vx + vy - k * w, vx - vy + k * w))

    def forward(self, speeds, steer_rad=None) -> Twist:
        fl, fr, rl, rr = speeds
        return Twist((fl + fr + rl + rr) / 4, (-fl + fr + rl - rr) / 4, (-fl + fr - rl + rr) / (4 * self._k()))


class Ackermann(Kinematics):
    """Rear-wheel drive with an electronic differential and a steering servo; cannot turn in place."""

    name, wheels = "ackermann", 2

    def inverse(self, twist: Twist) -> WheelCommand:
        limit = self.robot.steering.max_angle_rad
        if abs(twist.vx) < 1e-6:
            return WheelCommand((0.0, 0.0), 0.0)
        steer = math.atan(twist.omega * self.robot.wheel_base_m / twist.vx)
        steer = max(-limit, min(limit, steer))
        omega = twist.vx * math.tan(steer) / self.robot.wheel_base_m
        half = self.robot.track_width_m / 2
        return WheelCommand((twist.vx - omega * half, twist.vx + omega * half), steer)

    def forward(self, speeds, steer_rad=None) -> Twist:
        left, right = speeds
        return Twist((left + right) / 2, 0.0, (right - left) / self.robot.track_width_m)


KINEMATICS = {cls.name: cls for cls in (Differential, Mecanum, Ackermann)}


def make_kinematics(robot: RobotConfig) -> Kinematics:
    return KINEMATICS[robot.kinematics](robot)
