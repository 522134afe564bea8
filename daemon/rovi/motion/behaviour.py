"""The behaviour plug-in interface: what a behaviour sees each tick and what it may propose.

A behaviour is a class in ``rovi.motion.behaviours.NAME`` registered under ``NAME`` (the key the
config's ``behaviours:`` section uses), with typed ``Params`` (always carrying ``priority``) and
``propose(perception) -> Proposal | None``. ``None`` means "nothing to say"; the arbiter stops the
robot when nobody has anything to say.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar

from rovi.config.fields import opt
from rovi.config.schema import PidConfig, RobotConfig, SonarConfig
from rovi.motion.odometry import Goal, Pose
from rovi.vision.base import Detection

# Priority bands (higher wins): safety stop > explicit command > tracking / line > idle.
SAFETY, COMMAND, TRACKING, IDLE = 100, 75, 50, 0


@dataclass(frozen=True, slots=True)
class Beep:
    freq_hz: int = 1900
    on_ms: int = 200
    off_ms: int = 10
    repeat: int = 1


@dataclass(frozen=True, slots=True)
class SonarLight:
    """The sonar's own two RGB pixels: ``mode`` 0 steady, 1 breathing (``cycles`` per channel, 100 ms units)."""

    rgb1: tuple[int, int, int]
    rgb2: tuple[int, int, int]
    mode: int = 0
    cycles: tuple[int, int, int, int, int, int] = (0, 0, 0, 0, 0, 0)


@dataclass(frozen=True, slots=True)
class Proposal:
    """Body velocity plus actuator actions. ``stop`` asks for zero now, past the acceleration limit."""

    source: str
    priority: int
    vx: float = 0.0
    vy: float = 0.0
    omega: float = 0.0
    stop: bool = False
    reason: str = ""
    beep: Beep | None = None
    rgb: tuple[tuple[int, int, int, int], ...] = ()  # (index, r, g, b)
    servos: tuple[tuple[int, int, int], ...] = ()  # (id, pulse_us, duration_ms)
    sonar_rgb: SonarLight | None = None  # sent when it differs from what the sonar shows
    goal: Goal | None = None  # a behaviour driving to a point says where, and its errors (stats, STATUS=)
    # At most this fraction of the robot's speed and turn-rate limits this tick: the smallest any
    # proposal carries applies to the winner. ``limit_only``: the proposal limits, it never wins.
    speed_limit: float | None = None
    limit_only: bool = False


@dataclass(frozen=True, slots=True)
class Perception:
    """Everything a behaviour may look at in one tick. ``detections`` is empty when vision is stale."""

    t: float
    frame_t: float | None = None
    frame_size: tuple[int, int] | None = None
    detections: tuple[Detection, ...] = ()
    vision_ok: bool = False
    sonar_mm: int | None = None  # a usable reading (status OK, fresh: rovi.sonar.watch), else None
    sonar_t: float | None = None  # arrival time of that reading: tells a new reading from a repeated one
    sonar_expected: bool = False  # the robot has a sonar (IDENTIFY, or sonar.source i2c): None is a fault
    sonar_fault: str = ""  # why sonar_mm is None
    pose: Pose = field(default_factory=Pose)
    link_up: bool = True

    def by(self, detector: str, label: str | None = None) -> list[Detection]:
        return [d for d in self.detections if d.detector == detector and (label is None or d.label == label)]


@dataclass(frozen=True, slots=True)
class Env:
    """Robot-wide settings a behaviour may need (limits, PID gains)."""

    robot: RobotConfig
    pid: PidConfig
    sonar: SonarConfig = field(default_factory=SonarConfig)


class Behaviour:
    name: ClassVar[str] = ""
    needs_detectors: ClassVar[tuple[str, ...]] = ()  # detector names that must be configured

    @dataclass
    class Params:
        priority: int = opt(TRACKING, lo=0, hi=1000)

    @classmethod
    def check_detectors(cls, params: Any, detectors: dict[str, Any], ctx, path: tuple) -> None:
        """Rules across sections (the colour a tracker follows must be one the detector finds)."""

    def __init__(self, params: Any, env: Env):
        self.params = params
        self.env = env

    @property
    def priority(self) -> int:
        return self.params.priority

    def propose(self, p: Perception) -> Proposal | None:
        raise NotImplementedError

    def reset(self) -> None:
        """Forget state (called when the camera or link comes back)."""

    def needs_sonar(self) -> bool:
        """True when this behaviour, as configured, relies on the sonar (the daemon warns if there is none)."""
        return False

    def sonar_blind(self, p: Perception, moving: Proposal | None = None, **fields: Any) -> Proposal:
        """What to propose without a usable sonar reading, per ``sonar.on_stale`` (``fields``: extra Proposal fields).

        ``stop``: a stop saying why. ``slow``: ``moving`` (what the behaviour would do anyway) capped at
        ``sonar.slow_fraction``; without one, a limit on whichever proposal wins.
        """
        why = f"sonar: {p.sonar_fault or 'no reading'}"
        cfg = self.env.sonar
        if cfg.on_stale == "stop" or (moving is not None and moving.stop):
            return Proposal(self.name, self.priority, stop=True, reason=f"{why}: stopped", **fields)
        reason = f"{why}: slowed to {cfg.slow_fraction:.0%}"
        if moving is None:
            return Proposal(self.name, self.priority, speed_limit=cfg.slow_fraction, limit_only=True, reason=reason,
                            **fields)
        return dataclasses.replace(moving, speed_limit=cfg.slow_fraction,
                                   reason=f"{moving.reason}; {reason}" if moving.reason else reason, **fields)
