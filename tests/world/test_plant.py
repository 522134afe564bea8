"""The plant against geometry: wheel travel, collisions, the sonar's ray cast, pushes."""

import math

import pytest

from rovi.config.schema import RobotConfig, SteeringConfig
from rovi.world.config import SonarMount, WorldConfig
from rovi.world.model import Box, Wall, WorldFile
from rovi.world.plant import Plant, ray_hit
from rovi.world.timeline import Timeline

ROBOT = RobotConfig(wheel_radius_m=0.033, track_width_m=0.15, ticks_per_rev=1320)


def snap(world: WorldFile | None = None):
    return Timeline(world or WorldFile()).snapshot(0.0)


def drive(plant: Plant, per_step: list[float], steps: int, s, servos=()) -> list[float]:
    counts = [0.0] * 4
    plant.step(counts, list(servos), s)
    for _ in range(steps):
        counts = [c + d for c, d in zip(counts, per_step + [0.0] * (4 - len(per_step)))]
        plant.step(counts, list(servos), s)
    return counts


def test_equal_wheels_move_n_times_the_circumference_over_ticks_per_rev():
    plant = Plant(ROBOT, WorldConfig())
    drive(plant, [11.0, 11.0], 600, snap())  # 6600 ticks = 5 revolutions
    expected = 6600 * 2 * math.pi * 0.033 / 1320
    assert plant.pose.x == pytest.approx(expected, abs=1e-12)
    assert plant.pose.y == pytest.approx(0.0, abs=1e-12) and plant.pose.theta == pytest.approx(0.0, abs=1e-12)


def test_opposite_wheels_turn_in_place_by_the_track_width():
    plant = Plant(ROBOT, WorldConfig())
    per_step = 2.0
    drive(plant, [-per_step, per_step], 100, snap())
    arc = 200 * 2 * math.pi * 0.033 / 1320
    assert plant.pose.theta == pytest.approx(2 * arc / 0.15, rel=1e-9)
    assert math.hypot(plant.pose.x, plant.pose.y) < 1e-12


def test_motor_map_and_inversion_are_undone_like_the_daemon_does():
    robot = RobotConfig(motor_map=[2, 3], motor_invert=[True, False])
    plant = Plant(robot, WorldConfig())
    counts = [0.0, 0.0, 0.0, 0.0]
    plant.step(counts, [], snap())
    plant.step([0.0, 0.0, -1320.0, 1320.0], [], snap())  # channel 2 runs backwards: the left wheel forward
    assert plant.pose.x == pytest.approx(2 * math.pi * robot.wheel_radius_m)


def test_slip_and_wheel_scale_make_the_truth_fall_short_of_the_encoders():
    plant = Plant(ROBOT, WorldConfig(slip=0.1, wheel_scale=[1.0, 1.0]))
    drive(plant, [10.0, 10.0], 132, snap())
    assert plant.pose.x == pytest.approx(0.9 * 1320 * 2 * math.pi * 0.033 / 1320)


def test_ackermann_turns_by_the_steering_servo_not_the_wheels():
    robot = RobotConfig(kinematics="ackermann", wheel_base_m=0.2,
                        steering=SteeringConfig(servo=0, center_us=1500, us_per_rad=1000.0, max_angle_rad=0.5))
    plant = Plant(robot, WorldConfig())
    drive(plant, [10.0, 10.0], 100, snap(), servos=[1800])
    travelled = 1000 * 2 * math.pi * 0.033 / 1320
    assert plant.pose.theta == pytest.approx(travelled * math.tan(0.3) / 0.2, rel=1e-9)


def test_a_wall_stops_the_body_but_not_the_wheels_and_counts_one_collision():
    world = WorldFile(walls=[Wall(start=[0.5, -1.0], end=[0.5, 1.0])])
    plant = Plant(ROBOT, WorldConfig(footprint_radius_m=0.1))
    drive(plant, [20.0, 20.0], 400, snap(world))  # 8000 ticks ~ 1.26 m: through the wall if it let us
    assert plant.pose.x == pytest.approx(0.4, abs=0.01)
    assert plant.pose.x <= 0.4 + 1e-9
    assert plant.collisions == 1 and plant.colliding
    drive(plant, [-20.0, -20.0], 10, snap(world))  # backing away is allowed
    assert plant.pose.x < 0.4 - 0.05 and not plant.colliding


@pytest.mark.parametrize("distance", [0.25, 1.0, 3.2])
def test_sonar_ray_cast_returns_the_wall_distance_within_1mm(distance):
    sonar = SonarMount(x=0.08, cone_deg=0.0, range_mm=5000)
    world = WorldFile(walls=[Wall(start=[0.08 + distance, -2.0], end=[0.08 + distance, 2.0])])
    plant = Plant(ROBOT, WorldConfig(sonar=sonar))
    assert abs(plant.sonar_mm(snap(world)) - distance * 1000) <= 1.0


def test_sonar_cone_sees_the_nearest_echo_and_nothing_reads_as_range():
    box = Box(position=[0.6, 0.1], size=[0.1, 0.1])
    plant = Plant(ROBOT, WorldConfig(sonar=SonarMount(x=0.0, cone_deg=30.0, range_mm=4000)))
    with_box = plant.sonar_mm(snap(WorldFile(boxes=[box])))
    assert 500 <= with_box <= 650  # off-axis, inside the cone
    assert Plant(ROBOT, WorldConfig(sonar=SonarMount(x=0.0, cone_deg=0.0))).sonar_mm(snap(WorldFile(boxes=[box]))) == 4500
    assert plant.sonar_mm(snap()) == 4000


def test_ray_hit_misses_segments_behind_and_beside_the_ray():
    segs = [((-1.0, -1.0), (-1.0, 1.0)), ((1.0, 0.5), (2.0, 0.5))]
    assert ray_hit(0.0, 0.0, 0.0, segs) == math.inf
    assert ray_hit(0.0, 0.0, math.pi, segs) == pytest.approx(1.0)


def test_a_push_rolls_the_wheels_by_what_the_body_moved():
    plant = Plant(ROBOT, WorldConfig())
    ticks = plant.push_ticks(0.1, 0.0, 0.0)
    assert ticks[0] == pytest.approx(0.1 / (2 * math.pi * 0.033 / 1320))
    assert ticks[0] == pytest.approx(ticks[1])
    side = plant.push_ticks(0.0, 0.1, 0.0)  # a diff robot pushed sideways: the wheels slide, not roll
    assert side[0] == pytest.approx(0.0) and side[1] == pytest.approx(0.0)
