"""Odometry: theta in (-pi, pi], mecanum dead reckoning, count resets, goal errors."""

import math

import pytest

from rovi.config.schema import RobotConfig
from rovi.motion.kinematics import Twist, make_kinematics
from rovi.motion.odometry import Goal, Odometry, Pose, wrap


@pytest.mark.parametrize("angle, expected", [
    (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi, math.pi), (-3 * math.pi, math.pi),
    (0.0, 0.0), (2 * math.pi, 0.0), (math.pi / 2 + 4 * math.pi, math.pi / 2), (-math.pi + 1e-9, -math.pi + 1e-9),
    (math.pi + 0.1, -math.pi + 0.1),
])
def test_wrap_gives_minus_pi_exclusive_pi_inclusive(angle, expected):
    got = wrap(angle)
    assert -math.pi < got <= math.pi
    assert got == pytest.approx(expected, abs=1e-12)


def drive(odo, robot, twist, seconds, dt=0.02):
    """Feed the encoder counts the wheels of ``twist`` would produce, step by step."""
    k = make_kinematics(robot)
    per_m = robot.ticks_per_rev / (2 * math.pi * robot.wheel_radius_m)
    travelled = [0.0] * robot.wheels
    odo.update(tuple(0 for _ in travelled))
    for _ in range(int(round(seconds / dt))):
        travelled = [t + s * dt for t, s in zip(travelled, k.inverse(twist).speeds)]
        pose = odo.update(tuple(int(round(t * per_m)) for t in travelled))
    return pose


def test_a_half_turn_lands_on_plus_pi_never_minus_pi():
    robot = RobotConfig()
    odo = Odometry(make_kinematics(robot))
    # turning right by pi: atan2 would give -pi here
    pose = drive(odo, robot, Twist(0.0, 0.0, -math.pi / 2), 2.0)
    assert -math.pi < pose.theta <= math.pi
    assert abs(abs(pose.theta) - math.pi) < 0.01


def test_mecanum_strafe_and_turn_dead_reckon():
    robot = RobotConfig(kinematics="mecanum", motor_map=[0, 1, 2, 3])
    odo = Odometry(make_kinematics(robot))
    pose = drive(odo, robot, Twist(0.0, 0.1, 0.0), 2.0)
    assert pose.x == pytest.approx(0.0, abs=1e-3) and pose.y == pytest.approx(0.2, abs=1e-3)
    assert pose.theta == pytest.approx(0.0, abs=1e-3)
    # a circle: forward while turning, a full turn ends where it started
    odo = Odometry(make_kinematics(robot))
    pose = drive(odo, robot, Twist(0.1, 0.0, 2 * math.pi / 4.0), 4.0)
    assert math.hypot(pose.x, pose.y) < 0.005 and abs(pose.theta) < 0.01
    assert odo.distance_m == pytest.approx(0.4, rel=0.01)


def test_a_count_reset_re_anchors_instead_of_jumping():
    robot = RobotConfig()
    odo = Odometry(make_kinematics(robot))
    odo.update((0, 0))
    odo.update((10000, 10000))  # 1.57 m in one reading: farther than 2 s at full speed
    assert odo.pose == Pose() and odo.jumps == 1
    odo.update((10100, 10100))
    assert odo.pose.x == pytest.approx(100 * odo.metres_per_tick)


def test_goal_errors_are_distance_and_wrapped_bearing():
    g = Goal.toward(Pose(0.0, 0.0, math.radians(170)), -1.0, -0.1)
    assert g.e_d == pytest.approx(math.hypot(1.0, 0.1))
    # bearing -174.3 deg, heading 170 deg: turn left by 15.7 deg, not right by 344
    assert math.degrees(g.e_theta) == pytest.approx(15.71, abs=0.01)
    assert Goal.toward(Pose(1.0, 1.0, 0.5), 1.0, 1.0, heading=-0.5).e_theta == pytest.approx(-1.0)
