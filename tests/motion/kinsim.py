"""A tiny closed-loop world for behaviour tests: behaviours -> the real arbiter -> PWM -> motors with a
deadband and a lag -> wheels (slip, noise) -> the true pose and the encoders -> the real odometry ->
Perception; boxes for the sonar (a cone of rays) and for collisions (the robot is a disc; blocked, it
stops while its wheels keep turning, so odometry drifts as on a real floor)."""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from rovi.config.schema import PidConfig, RobotConfig
from rovi.motion.arbiter import Arbiter, Decision
from rovi.motion.behaviour import Perception
from rovi.motion.kinematics import Twist, make_kinematics
from rovi.motion.odometry import Odometry, Pose, wrap


@dataclass(frozen=True)
class Box:
    x0: float
    y0: float
    x1: float
    y1: float

    def distance(self, x: float, y: float) -> float:
        dx = max(self.x0 - x, 0.0, x - self.x1)
        dy = max(self.y0 - y, 0.0, y - self.y1)
        return math.hypot(dx, dy)

    def ray(self, x: float, y: float, a: float) -> float:
        """Distance along the ray from (x, y) at angle a to this box (slab method), inf when missed."""
        c, s = math.cos(a), math.sin(a)
        lo, hi = -math.inf, math.inf
        for p, d, b0, b1 in ((x, c, self.x0, self.x1), (y, s, self.y0, self.y1)):
            if abs(d) < 1e-12:
                if not b0 <= p <= b1:
                    return math.inf
                continue
            t0, t1 = (b0 - p) / d, (b1 - p) / d
            lo, hi = max(lo, min(t0, t1)), min(hi, max(t0, t1))
        if hi < max(lo, 0.0):
            return math.inf
        return max(lo, 0.0)


def room(size: float = 3.0, wall: float = 0.05) -> list[Box]:
    h = size / 2
    return [Box(-h - wall, -h - wall, h + wall, -h), Box(-h - wall, h, h + wall, h + wall),
            Box(-h - wall, -h, -h, h), Box(h, -h, h + wall, h)]


@dataclass
class Sim:
    robot: RobotConfig = field(default_factory=RobotConfig)
    pid: PidConfig = field(default_factory=PidConfig)
    tick_s: float = 0.05  # control period (the pipeline's 20 Hz)
    substeps: int = 5
    motor_tau_s: float = 0.05
    deadband_pwm: int = 0  # |PWM| below this does not turn the motor
    slip: float = 0.0  # fraction of wheel travel lost to the floor
    wheel_noise: float = 0.0  # std-dev of per-step slip, fraction
    tick_noise: int = 0  # +- this many ticks of jitter on each encoder reading
    boxes: list[Box] = field(default_factory=list)
    footprint_m: float = 0.1
    sonar_x_m: float = 0.08
    sonar_cone_deg: float = 15.0
    sonar_noise_mm: float = 0.0
    sonar_period_s: float = 0.05
    start: Pose = field(default_factory=Pose)
    seed: int = 0

    def __post_init__(self):
        self.rng = random.Random(self.seed)
        self.kin = make_kinematics(self.robot)
        self.arbiter = Arbiter(self.robot, self.pid)
        self.odometry = Odometry(self.kin)
        self.ticks_per_m = self.robot.ticks_per_rev / (2 * math.pi * self.robot.wheel_radius_m)
        self.true = self.start
        self.t = 0.0
        self.speeds = [0.0] * self.robot.wheels  # rim speeds now
        self.travel = [0.0] * self.robot.wheels  # metres each wheel turned
        self.path: list[tuple[float, Pose]] = [(0.0, self.true)]
        self.collisions = 0  # times it ran into something (one per contact, however long it pushes)
        self._blocked = False
        self.sonar_mm: int | None = None
        self.sonar_t: float | None = None
        self._next_sonar = 0.0
        self.decisions: list[Decision] = []
        self.odometry.update(self._counts())

    def _counts(self) -> tuple[int, ...]:
        j = self.tick_noise
        return tuple(int(round(d * self.ticks_per_m)) + (self.rng.randint(-j, j) if j else 0) for d in self.travel)

    def _pwm_per_wheel(self, motors) -> list[int]:
        invert = self.robot.motor_invert or [False] * self.robot.wheels
        return [(-1 if inv else 1) * motors[ch] for ch, inv in zip(self.robot.motor_map, invert)]

    def _read_sonar(self) -> None:
        if self.t + 1e-9 < self._next_sonar:
            return
        self._next_sonar = self.t + self.sonar_period_s
        p = self.true
        sx, sy = p.x + self.sonar_x_m * math.cos(p.theta), p.y + self.sonar_x_m * math.sin(p.theta)
        half = math.radians(self.sonar_cone_deg) / 2
        nearest = min((b.ray(sx, sy, p.theta + half * f) for b in self.boxes for f in (-1, -0.5, 0, 0.5, 1)),
                      default=math.inf)
        mm = min(4500.0, nearest * 1000) + (self.rng.gauss(0.0, self.sonar_noise_mm) if self.sonar_noise_mm else 0.0)
        self.sonar_mm, self.sonar_t = int(max(0.0, mm)), self.t

    def perception(self) -> Perception:
        self._read_sonar()
        return Perception(t=self.t, pose=self.odometry.pose, sonar_mm=self.sonar_mm, sonar_t=self.sonar_t)

    def step(self, behaviours) -> Decision:
        p = self.perception()
        decision = self.arbiter.decide([b.propose(p) for b in behaviours], self.t)
        self.decisions.append(decision)
        pwm = self._pwm_per_wheel(decision.motors)
        dt = self.tick_s / self.substeps
        for _ in range(self.substeps):
            for i, value in enumerate(pwm):
                target = 0.0 if abs(value) < self.deadband_pwm else value / 255 * self.robot.max_wheel_speed_mps
                self.speeds[i] += (target - self.speeds[i]) * min(1.0, dt / self.motor_tau_s)
            wheel = [s * dt for s in self.speeds]
            ground = [w * (1 - self.slip) * (1 + (self.rng.gauss(0.0, self.wheel_noise) if self.wheel_noise else 0.0))
                      for w in wheel]
            self.travel = [a + w for a, w in zip(self.travel, wheel)]
            self._move(self.kin.forward(tuple(ground)))
        self.t += self.tick_s
        self.path.append((self.t, self.true))
        self.odometry.update(self._counts())
        return decision

    def _move(self, step: Twist) -> None:
        p = self.true
        mid = p.theta + step.omega / 2
        new = Pose(p.x + step.vx * math.cos(mid) - step.vy * math.sin(mid),
                   p.y + step.vx * math.sin(mid) + step.vy * math.cos(mid), wrap(p.theta + step.omega))
        if any(b.distance(new.x, new.y) < self.footprint_m for b in self.boxes):
            if not self._blocked:
                self.collisions += 1
            self._blocked = True
            self.true = Pose(p.x, p.y, new.theta)  # blocked: it may still turn on the spot
            return
        self._blocked = False
        self.true = new

    def push(self, forward_m: float = 0.0, left_m: float = 0.0, turn_rad: float = 0.0) -> None:
        """Someone shoves the robot: it moves, and its wheels turn with it (a diff robot cannot be
        shoved sideways without skidding, so give it forward and turn only)."""
        wheels = self.kin.inverse(Twist(forward_m, left_m, turn_rad)).speeds  # as metres for a 1 s "twist"
        self.travel = [a + w for a, w in zip(self.travel, wheels)]
        self._move(Twist(forward_m, left_m, turn_rad))
        self.odometry.update(self._counts())

    def run(self, behaviours, seconds: float, until=None) -> None:
        for _ in range(int(round(seconds / self.tick_s))):
            self.step(behaviours)
            if until is not None and until(self):
                return

    @property
    def travelled_m(self) -> float:
        return sum(math.hypot(b.x - a.x, b.y - a.y) for (_, a), (_, b) in zip(self.path, self.path[1:]))
