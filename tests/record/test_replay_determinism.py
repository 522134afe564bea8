"""Replay relies on every shipped behaviour and the arbiter deciding from the Perception alone.

The same Perceptions fed to fresh instances twice, the second time with the process's clocks and random
generators moved far away, must give the same proposals and decisions: a behaviour that read the wall or
monotonic clock, or drew a random number, instead of using Perception.t would fail here.
"""

from __future__ import annotations

import math
import random
import time
from pathlib import Path

import numpy as np

from rovi.config.fields import Context
from rovi.config.schema import PidConfig, RobotConfig, SonarConfig
from rovi.motion.arbiter import Arbiter
from rovi.motion.behaviour import Env, Perception
from rovi.motion.behaviours import build_behaviours, builtin_behaviours
from rovi.motion.odometry import Pose
from rovi.record import channels
from rovi.vision.color import ColorBlob
from rovi.vision.line import LineDetection
from rovi.vision.qr import QRDetection

DETECTORS = {"color": {"colors": ["red", "green", "blue"]}, "line": {}, "qr": {}}
BEHAVIOURS = {  # every shipped behaviour, at priorities that let each of them win some ticks
    "sonar_stop": {"stop_mm": 150},
    "qr_moves": {"duration_s": 0.5},
    "avoid": {"priority": 40},
    "color_track": {"color": "red", "forward_mps": 0.05, "priority": 60},
    "track": {"color": "green", "mode": "both", "priority": 55},
    "line_follow": {"priority": 45},
    "color_reaction": {"priority": 30, "min_area": 300},
    "color_warning": {"priority": 20, "min_area": 300},
    "goto": {"waypoints": [[0.5, 0.2], [0.0, 0.4]], "loop": True, "priority": 10},
    "polygon": {"priority": 5},
    "report": {"journal": False, "interval_s": 0.2},
}
TICKS, HZ = 240, 20.0


def blob(color: str, x: float, r: float, track: int, age: int) -> ColorBlob:
    return ColorBlob("color", color, (x, 120.0), (int(x - r), int(120 - r), int(2 * r), int(2 * r)), 1.0,
                     color=color, area=math.pi * r * r, pixels=int(math.pi * r * r), circle=(x, 120.0, r),
                     circularity=0.9, track_id=track, age=age)


def perceptions() -> list[Perception]:
    out = []
    for k in range(TICKS):
        t = 500.0 + k / HZ
        dets = [blob("red", 160 + 90 * math.sin(k / 15), 15 + 10 * (k % 50) / 50, 1, k + 1)]
        if 60 <= k < 150:
            dets.append(blob("green", 200 - k / 2, 25.0, 2, k - 59))
        dets.append(LineDetection("line", "black", (160 + 40 * math.sin(k / 20), 200.0), None, 0.9,
                                  deflection_deg=20 * math.sin(k / 20), offset_px=40 * math.sin(k / 20),
                                  lost=90 <= k < 100))
        if k in range(30, 40) or k in range(170, 175):
            dets.append(QRDetection("qr", "1" if k < 100 else "3", (100.0, 100.0), (80, 80, 40, 40)))
        sonar = None if 200 <= k < 210 else int(800 - 3 * (k % 120))
        # every third tick has no new frame (frame_t repeats), as when the camera is slower than tick_hz
        out.append(Perception(t=t, frame_t=t - 0.02 - (k % 3 == 2) / HZ, frame_size=(320, 240),
                              detections=tuple(dets), vision_ok=not 120 <= k < 125,
                              sonar_mm=sonar, sonar_t=t - (k % 2) * 0.05 if sonar is not None else None,
                              sonar_expected=True, sonar_fault="" if sonar is not None else "stale",
                              pose=Pose(0.3 * math.sin(k / 40), 0.2 * (1 - math.cos(k / 40)),
                                        math.atan2(math.sin(k / 30), math.cos(k / 30)))))
    return out


def run_once() -> list:
    ctx = Context(lambda path: "test", Path("."))
    robot = RobotConfig(motor_map=[0, 1])
    env = Env(robot, PidConfig(), SonarConfig())
    behaviours = build_behaviours(BEHAVIOURS, env, ctx, DETECTORS)
    assert not ctx.problems, ctx.problems
    assert sorted(b.name for b in behaviours) == sorted(builtin_behaviours())
    arbiter = Arbiter(robot, PidConfig())
    trace = []
    for p in perceptions():
        proposals = [(b.name, b.propose(p)) for b in behaviours]
        decision = arbiter.decide([prop for _, prop in proposals], p.t)
        trace.append((channels.plain(proposals), channels.decision_body(decision)))
    return trace


def test_behaviours_and_arbiter_decide_from_the_perception_alone(monkeypatch):
    first = run_once()
    spoke = {name for proposals, _ in first for name, p in proposals if p is not None}
    assert spoke == set(BEHAVIOURS) - {"report"}, spoke  # each has something to say (report only logs)
    assert len({d["source"] for _, d in first}) >= 4  # and several win ticks

    rng = random.Random(7)
    clock = [1e9]

    def jumpy() -> float:  # every read sees a different, far-off time
        clock[0] += rng.uniform(0.5, 500.0)
        return clock[0]

    for name in ("time", "monotonic", "perf_counter"):
        monkeypatch.setattr(time, name, jumpy)
    for name in ("time_ns", "monotonic_ns", "perf_counter_ns"):
        monkeypatch.setattr(time, name, lambda: int(jumpy() * 1e9))
    random.seed(12345)
    np.random.seed(54321)
    second = run_once()
    for k, (a, b) in enumerate(zip(first, second)):
        assert a == b, f"tick {k} differs"
