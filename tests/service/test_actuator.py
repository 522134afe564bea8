"""The actuator sends the sonar's RGB only when it changes, and reads wheel speeds in wheel order."""

import math
from types import SimpleNamespace

import pytest

from rovi.config.schema import PidConfig, RobotConfig
from rovi.link.messages import EncodersWheel
from rovi.motion.arbiter import Arbiter
from rovi.motion.behaviour import Proposal, SonarLight
from rovi.service.actuator import Actuator

GREEN = SonarLight((0, 255, 0), (0, 255, 0))
RED = SonarLight((255, 0, 0), (255, 0, 0), mode=1, cycles=(10, 0, 0, 10, 0, 0))


class FakeRobot:
    def __init__(self):
        self.calls: list[tuple] = []
        self.sonar_ok = True

    def set_motors(self, values, mode=0):
        return 1

    def sonar_rgb(self, mode, rgb1, rgb2, cycles=(0,) * 6):
        self.calls.append((mode, rgb1, rgb2, tuple(cycles)))
        return 7 if self.sonar_ok else None  # None: not sent (link down)

    def __getattr__(self, name):  # beep, rgb, servos: not under test
        return lambda *a, **k: 1


def apply_all(lights, robot=None):
    robot = robot or FakeRobot()
    act = Actuator(robot, RobotConfig(), PidConfig())
    arbiter = Arbiter(RobotConfig(), PidConfig())
    for i, light in enumerate(lights):
        act.apply(arbiter.decide([Proposal("avoid", 50, vx=0.1, sonar_rgb=light)], i * 0.05))
    return robot, act


def test_sonar_rgb_goes_out_only_on_change():
    robot, _ = apply_all([GREEN, GREEN, None, GREEN, RED, RED, GREEN])
    assert robot.calls == [(0, (0, 255, 0), (0, 255, 0), (0,) * 6), (1, (255, 0, 0), (255, 0, 0), (10, 0, 0, 10, 0, 0)),
                           (0, (0, 255, 0), (0, 255, 0), (0,) * 6)]


def test_an_unsent_sonar_rgb_is_tried_again():
    robot = FakeRobot()
    robot.sonar_ok = False
    act = Actuator(robot, RobotConfig(), PidConfig())
    arbiter = Arbiter(RobotConfig(), PidConfig())
    act.apply(arbiter.decide([Proposal("avoid", 50, sonar_rgb=GREEN)], 0.0))
    robot.sonar_ok = True
    act.apply(arbiter.decide([Proposal("avoid", 50, sonar_rgb=GREEN)], 0.05))
    act.apply(arbiter.decide([Proposal("avoid", 50, sonar_rgb=GREEN)], 0.10))
    assert len(robot.calls) == 2


def test_wheel_speeds_undo_the_channel_map_and_inversion():
    cfg = RobotConfig(motor_map=[3, 1], motor_invert=[True, False])
    act = Actuator(FakeRobot(), cfg, PidConfig())
    enc = SimpleNamespace(wheels=(EncodersWheel(0, 0), EncodersWheel(0, 660), EncodersWheel(0, 0), EncodersWheel(0, 1320)))
    per_rev = 2 * math.pi * cfg.wheel_radius_m
    left, right = act.wheel_speeds(enc)
    assert left == pytest.approx(-per_rev) and right == pytest.approx(per_rev / 2)
