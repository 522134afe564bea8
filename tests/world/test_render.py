"""The world renderer against geometry and against rovi's own detectors.

Geometry comes from ``rovi.world.camera.project`` (the pinhole model) and from casting rays by
hand; the detectors are the shipped ones with their default thresholds, so a renderer that
draws in the wrong place, the wrong size or the wrong colour fails here.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from rovi.vision.apriltag import AprilTagDetector, camera_params
from rovi.vision.color import ColorBlob, ColorDetector
from rovi.vision.line import SEED_STRIPS, LineDetector
from rovi.vision.qr import QRDetector
from rovi.vision.scene_markers import apriltag_bitmap
from rovi.vision.traffic_light import TrafficLightDetector
from rovi.world.camera import camera_pose, intrinsics, project
from rovi.world.config import CameraMount, ImageEffects
from rovi.world.model import Ball, Box, Card, Floor, Tape, TrafficLight, Wall, WorldFile, color_bgr
from rovi.world.render import Renderer, clip_near, paint_order
from rovi.world.timeline import Timeline

W, H = 640, 480
NO_EFFECTS = ImageEffects(noise=0.0)
LEVEL = CameraMount(tilt_deg=5.0)  # looks nearly level: upright things at 0.3-1 m fill the view


def render(world: WorldFile, pose=(0.0, 0.0, 0.0), mount: CameraMount = CameraMount(),
           effects: ImageEffects = NO_EFFECTS, seed: int = 0, t: float = 0.0):
    cam = intrinsics(W, H, mount)
    renderer = Renderer(world, cam, effects, seed)
    cam_pose = camera_pose(*pose, mount)
    return renderer.render(cam_pose, Timeline(world).snapshot(t)), cam_pose, cam, renderer


def plain(**kw) -> WorldFile:
    kw.setdefault("floor", Floor(color="grey"))
    return WorldFile(**kw)


def upright_corners(card: Card) -> np.ndarray:
    """World corners of an upright card's printed symbol (margins excluded): TL, TR, BR, BL as seen from its front."""
    yaw = math.radians(card.yaw_deg)
    n = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    right, up = np.array([-n[1], n[0], 0.0]), np.array([0.0, 0.0, 1.0])
    edge = card.size * (1 + 2 * card.margin)
    centre = np.array([card.position[0], card.position[1], card.elevation + edge / 2])
    h = card.size / 2
    return np.array([centre + h * (-right + up), centre + h * (right + up), centre + h * (right - up),
                     centre + h * (-right - up)])


# -- geometry -----------------------------------------------------------------------------------


def _subpixel_quad(gray: np.ndarray) -> np.ndarray:
    """Corners of the one dark quadrilateral on a light ground: edges located to sub-pixel by
    the mid-level crossing along their normals, fitted with lines and intersected."""
    _, binary = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)
    contour = max(cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0], key=cv2.contourArea)
    rough = cv2.approxPolyDP(contour, 0.02 * cv2.arcLength(contour, True), True).reshape(-1, 2).astype(np.float64)
    assert len(rough) == 4
    dark, light = float(np.percentile(gray, 1)), float(np.percentile(gray, 99))
    mid = (dark + light) / 2
    lines = []
    for a, b in zip(rough, np.roll(rough, -1, axis=0)):
        d = (b - a) / np.linalg.norm(b - a)
        n = np.array([-d[1], d[0]])
        points = []
        for f in np.linspace(0.15, 0.85, 40):
            p = a + (b - a) * f
            steps = np.linspace(-5, 5, 101)
            xs = (p[0] + steps * n[0]).astype(np.float32).reshape(1, -1)
            ys = (p[1] + steps * n[1]).astype(np.float32).reshape(1, -1)
            profile = cv2.remap(gray.astype(np.float32), xs, ys, cv2.INTER_LINEAR).ravel()
            above = profile > mid
            cross = np.nonzero(above[1:] != above[:-1])[0]
            if len(cross) != 1:
                continue
            i = cross[0]
            s = steps[i] + (mid - profile[i]) / (profile[i + 1] - profile[i]) * (steps[i + 1] - steps[i])
            points.append(p + s * n)
        vx, vy, x0, y0 = cv2.fitLine(np.array(points, np.float32), cv2.DIST_L2, 0, 0.01, 0.01).ravel()
        lines.append(np.cross([x0, y0, 1.0], [x0 + vx, y0 + vy, 1.0]))
    corners = [np.cross(lines[i - 1], lines[i]) for i in range(4)]
    return np.array([c[:2] / c[2] for c in corners])


@pytest.mark.parametrize("position, yaw", [((0.5, 0.0), 180.0), ((0.7, 0.12), 200.0), ((0.4, -0.08), 160.0),
                                           ((0.9, 0.05), 190.0)])
def test_card_corners_land_where_the_pinhole_model_puts_them(position, yaw):
    card = Card(kind="color", color="black", size=0.1, margin=0.0, position=list(position), yaw_deg=yaw,
                elevation=0.07)
    world = plain(floor=Floor(color="white"), cards=[card])
    frame, pose, cam, _ = render(world, mount=LEVEL)
    found = _subpixel_quad(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY))
    truth, depth = project(upright_corners(card), pose, cam)
    assert np.all(depth > 0)
    error = np.linalg.norm(found[:, None, :] - truth[None, :, :], axis=2).min(axis=0)
    assert error.max() <= 1.0, (found, truth)


def test_a_wall_reaching_behind_the_camera_covers_exactly_the_pixels_its_rays_hit():
    wall = Wall(start=[-1.0, -0.15], end=[1.5, -0.05], height=0.3, color="blue")
    world = plain(walls=[wall])
    frame, pose, cam, _ = render(world)
    assert np.any(pose.to_camera(np.array([[-1.0, -0.15, 0.0]]))[:, 2] < 0)  # one end is behind the camera
    us, vs = np.meshgrid(np.arange(0, W, 4), np.arange(0, H, 4))
    rays = np.stack([(us - cam.cx) / cam.fx, (vs - cam.cy) / cam.fy, np.ones_like(us, dtype=float)], -1) @ pose.rotation
    a, b = np.array(wall.start), np.array(wall.end)
    n = np.array([-(b - a)[1], (b - a)[0]])
    t = ((a - pose.center[:2]) @ n) / (rays[..., :2] @ n)
    hit = pose.center + t[..., None] * rays
    along = ((hit[..., :2] - a) @ (b - a)) / ((b - a) @ (b - a))
    on_wall = (t > 0) & (along >= 0) & (along <= 1) & (hit[..., 2] >= 0) & (hit[..., 2] <= wall.height)
    blue = frame[vs, us, 0].astype(int) - frame[vs, us, 2].astype(int) > 60
    assert on_wall.sum() > 1000
    assert np.mean(blue != on_wall) < 0.01


def test_clip_near_keeps_the_part_in_front():
    square = np.array([[-1, 0, -1.0], [1, 0, -1.0], [1, 0, 1.0], [-1, 0, 1.0]])
    clipped = clip_near(square, 0.5)
    assert np.all(clipped[:, 2] >= 0.5 - 1e-12) and len(clipped) == 4
    assert sorted(map(tuple, np.round(clipped, 9))) == [(-1, 0, 0.5), (-1, 0, 1), (1, 0, 0.5), (1, 0, 1)]
    assert len(clip_near(square * [1, 1, -1] - [0, 0, 2], 0.5)) == 0


def test_nothing_above_the_horizon_is_floor():
    world = plain(floor=Floor(size=[100.0, 100.0], origin=[-50.0, -50.0], color="black", outside="white",
                              mm_per_px=50.0))
    mount = CameraMount(tilt_deg=-10.0)
    frame, pose, cam, _ = render(world, mount=mount)
    horizon = cam.cy + cam.fy * math.tan(math.radians(10.0))  # row of the horizon, looking 10 degrees up
    assert np.all(frame[: int(horizon) - 1] == color_bgr("white"))
    assert np.all(frame[int(horizon) + 20:] == color_bgr("black"))  # near floor, well within the 100 m floor


@pytest.mark.parametrize("yaw_deg, offset", [(0, 0.0), (-25, 0.0), (12, 0.02), (30, -0.02), (-8, 0.04)])
def test_line_deflection_on_a_straight_tape_matches_its_projection(yaw_deg, offset):
    yaw = math.radians(yaw_deg)
    through = np.array([0.25, offset])
    d = np.array([math.cos(yaw), math.sin(yaw)])
    tape = Tape(points=[list(through - 2 * d), list(through + 2 * d)], width=0.02, color="black")
    world = plain(floor=Floor(color="grey", mm_per_px=2.0, texture=4.0), tape=[tape])
    frame, pose, cam, _ = render(world, effects=ImageEffects(noise=2.0))
    (line,) = LineDetector().detect(frame)
    assert not line.lost and line.confidence == 1.0
    s = np.linspace(-2, 2, 40001)
    centre = np.column_stack([through + s[:, None] * d, np.zeros_like(s)])
    uv, depth = project(centre, pose, cam)
    ok = depth > 0.02
    order = np.argsort(uv[ok, 1])
    rows = [((int(top * H) + max(int(top * H) + 1, int(bottom * H)) - 1) / 2, weight) for top, bottom, weight in SEED_STRIPS]
    cx = sum(np.interp(v, uv[ok, 1][order], uv[ok, 0][order]) * w for v, w in rows) / sum(w for _, w in rows)
    expected = math.degrees(-math.atan((cx - W / 2) / (H / 2)))
    assert abs(line.deflection_deg - expected) <= 1.0, (line.deflection_deg, expected)
    assert abs(expected) > 3 or yaw_deg == 0  # the check is not vacuous


# -- detectors ----------------------------------------------------------------------------------


def _blobs(frame: np.ndarray, colors=("red", "green", "blue")) -> list[ColorBlob]:
    detector = ColorDetector(ColorDetector.Params(colors=list(colors)))
    return [b for b in detector.detect(frame) if isinstance(b, ColorBlob)]


@pytest.mark.parametrize("color", ["red", "green", "blue", "yellow"])
@pytest.mark.parametrize("xy", [(0.5, 0.0), (0.35, 0.1), (0.8, -0.2)])
def test_a_ball_is_found_where_and_as_big_as_projected(color, xy):
    ball = Ball(color=color, radius=0.03, position=list(xy))
    frame, pose, cam, renderer = render(plain(balls=[ball]), effects=ImageEffects(noise=2.0))
    u, v, r = renderer.project_ball(xy, 0.03, pose)
    found = [b for b in _blobs(frame, (color,)) if b.color == color]
    assert len(found) == 1, found
    x, y, radius = found[0].circle
    assert math.dist((x, y), (u, v)) <= 2.0 and abs(radius - r) <= 2.0, ((x, y, radius), (u, v, r))


@pytest.mark.parametrize("xy", [(0.4, 0.0), (0.8, 0.0), (0.3, 0.15), (1.5, -0.5)])
def test_project_ball_is_the_outline_of_the_sphere(xy):
    """Against the sphere's circle of tangency, projected point by point and fitted."""
    r = 0.03
    mount = CameraMount()
    cam, pose = intrinsics(W, H, mount), camera_pose(0, 0, 0, mount)
    u, v, radius = Renderer(plain(), cam, NO_EFFECTS).project_ball(xy, r, pose)
    c = np.array([xy[0], xy[1], r]) - pose.center
    dist = np.linalg.norm(c)
    axis = c / dist
    e1 = np.cross(axis, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    turn = np.linspace(0, 2 * np.pi, 360, endpoint=False)[:, None]
    rho = r * math.sqrt(dist ** 2 - r ** 2) / dist
    circle = pose.center + axis * (dist ** 2 - r ** 2) / dist + rho * (np.cos(turn) * e1 + np.sin(turn) * e2)
    uv, _ = project(circle, pose, cam)
    (eu, ev), (da, db), _ = cv2.fitEllipse(uv.astype(np.float32))
    assert math.dist((u, v), (eu, ev)) < 0.05 and radius == pytest.approx(max(da, db) / 2, abs=0.05)


def test_ball_size_follows_perspective_and_behind_is_none():
    renderer = Renderer(plain(), intrinsics(W, H, CameraMount()), NO_EFFECTS)
    pose = camera_pose(0, 0, 0, CameraMount())
    near, far = renderer.project_ball((0.4, 0.0), 0.03, pose), renderer.project_ball((0.8, 0.0), 0.03, pose)
    assert 1.8 < near[2] / far[2] < 2.2
    assert renderer.project_ball((-0.5, 0.0), 0.03, pose) is None


def test_a_wall_in_front_of_a_ball_hides_it_and_one_behind_does_not():
    ball = Ball(color="red", radius=0.04, position=[0.8, 0.0])
    hidden = render(plain(balls=[ball], walls=[Wall(start=[0.5, -0.5], end=[0.5, 0.5], height=0.3)]))[0]
    shown = render(plain(balls=[ball], walls=[Wall(start=[1.0, -0.5], end=[1.0, 0.5], height=0.3)]))[0]
    assert not [b for b in _blobs(hidden) if b.color == "red"]
    assert [b for b in _blobs(shown) if b.color == "red"]


def test_a_ball_near_the_end_of_a_long_wall_is_in_front_of_it():
    # the wall's centre is nearer than the ball: ordering by centre distance alone would hide the ball
    ball = Ball(color="red", radius=0.04, position=[1.9, 0.9])
    world = plain(balls=[ball], walls=[Wall(start=[2.0, -1.0], end=[2.0, 1.0], height=0.3, color="white")])
    mount = CameraMount(tilt_deg=5.0)
    frame, pose, cam, renderer = render(world, pose=(0.0, 0.0, math.atan2(0.9, 1.9)), mount=mount)
    u, v, r = renderer.project_ball((1.9, 0.9), 0.04, pose)
    (blob,) = [b for b in _blobs(frame) if b.color == "red"]
    assert math.dist(blob.center, (u, v)) <= 2.0


def test_box_faces_hide_what_is_behind_the_box():
    ball = Ball(color="green", radius=0.03, position=[0.9, 0.0])
    box = Box(position=[0.6, 0.0], size=[0.1, 0.3], yaw_deg=30, height=0.2, color="white")
    assert not [b for b in _blobs(render(plain(balls=[ball], boxes=[box]))[0]) if b.color == "green"]
    assert [b for b in _blobs(render(plain(balls=[ball]))[0]) if b.color == "green"]


def test_paint_order_is_far_to_near_for_nested_items():
    world = plain(walls=[Wall(start=[1.0, -1.0], end=[1.0, 1.0]), Wall(start=[0.6, -0.1], end=[0.6, 0.1])],
                  balls=[Ball(position=[0.8, 0.0]), Ball(position=[0.4, 0.0])])
    _, pose, _, renderer = render(world)
    items = paint_order(renderer._items(pose, Timeline(world).snapshot(0)))
    assert [round(float(i.points[:, 0].mean()), 1) for i in items] == [1.0, 0.8, 0.6, 0.4]


@pytest.mark.parametrize("distance, yaw", [(0.3, 180.0), (0.6, 195.0), (1.0, 170.0)])
def test_an_apriltag_card_is_found_with_its_pose(distance, yaw):
    card = Card(kind="apriltag", id=23, size=0.1, position=[distance, 0.02], yaw_deg=yaw,
                elevation=0.12 - 0.065 if distance < 0.5 else 0.05)
    frame, pose, cam, _ = render(plain(cards=[card]), mount=LEVEL, effects=ImageEffects(noise=2.0))
    detector = AprilTagDetector(AprilTagDetector.Params(tag_size=0.1, **camera_params(cam)))
    (tag,) = detector.detect(frame)
    assert tag.tag_id == 23 and tag.hamming == 0
    centre = upright_corners(card).mean(axis=0)
    truth = pose.to_camera(centre[None, :])[0]
    assert np.linalg.norm(np.array(tag.pose.tvec) - truth) <= 0.02 * np.linalg.norm(truth)


@pytest.mark.parametrize("distance", [0.3, 0.6, 1.0])
def test_a_qr_card_is_read(distance):
    card = Card(kind="qr", payload="turn left 90", size=0.1, position=[distance, -0.03], yaw_deg=185.0,
                elevation=0.12 - 0.065 if distance < 0.5 else 0.05)
    frame = render(plain(cards=[card]), mount=LEVEL, effects=ImageEffects(noise=2.0))[0]
    assert [d.label for d in QRDetector().detect(frame)] == ["turn left 90"]


def test_a_card_seen_from_behind_shows_no_code():
    card = Card(kind="qr", payload="hello", size=0.1, position=[0.5, 0.0], yaw_deg=0.0, elevation=0.07)
    frame = render(plain(cards=[card]), mount=LEVEL)[0]
    assert QRDetector().detect(frame) == []


@pytest.mark.parametrize("yaw", [0.0, 90.0, 180.0, 270.0])
def test_flat_cards_on_the_floor_are_read_unmirrored(yaw):
    cards = [Card(kind="qr", payload="flat", size=0.07, position=[0.25, 0.055], yaw_deg=yaw, upright=False),
             Card(kind="apriltag", id=101, size=0.06, position=[0.25, -0.055], yaw_deg=yaw, upright=False)]
    frame, pose, cam, _ = render(plain(cards=cards), mount=CameraMount(tilt_deg=50.0), effects=ImageEffects(noise=2.0))
    assert [d.label for d in QRDetector().detect(frame)] == ["flat"]
    (tag,) = AprilTagDetector(AprilTagDetector.Params(tag_size=0.06, **camera_params(cam))).detect(frame)
    assert tag.tag_id == 101  # a mirrored tag would not decode as its id


@pytest.mark.parametrize("yaw", [30.0, 135.0, 250.0])
def test_a_flat_tag_rectified_by_its_true_corners_is_its_bitmap(yaw):
    # any yaw: aruco itself misses some steep, turned views, so compare pixels instead
    card = Card(kind="apriltag", id=101, size=0.06, position=[0.25, -0.04], yaw_deg=yaw, upright=False)
    frame, pose, cam, _ = render(plain(cards=[card]), mount=CameraMount(tilt_deg=50.0))
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    up, right = np.array([c, s, 0.0]), np.array([s, -c, 0.0])  # the symbol's top points along the yaw
    centre, h = np.array([*card.position, 0.0]), card.size / 2
    corners = np.array([centre + h * (-right + up), centre + h * (right + up), centre + h * (right - up),
                        centre + h * (-right - up)])
    uv, _ = project(corners, pose, cam)
    side = 100
    square = np.float32([[0, 0], [side, 0], [side, side], [0, side]])
    rectified = cv2.warpPerspective(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY),
                                    cv2.getPerspectiveTransform(uv.astype(np.float32), square), (side, side))
    bitmap, _ = apriltag_bitmap(101, margin_cells=0)
    printed = np.where(cv2.resize(bitmap, (side, side), interpolation=cv2.INTER_NEAREST) > 127, 235, 25)
    assert np.abs(rectified.astype(int) - printed).mean() < 15
    assert np.abs(rectified.astype(int) - printed[:, ::-1]).mean() > 50  # and not its mirror image


@pytest.mark.parametrize("state", ["red", "yellow", "green", "off"])
@pytest.mark.parametrize("distance", [0.5, 1.0])
def test_a_traffic_light_is_read_in_each_state(state, distance):
    light = TrafficLight(position=[distance, 0.05], yaw_deg=185.0, height=0.15, schedule=[[0.0, state]])
    ball = Ball(color="red" if state != "red" else "green", radius=0.03, position=[0.4, -0.12])
    frame = render(plain(traffic_lights=[light], balls=[ball]), mount=LEVEL, effects=ImageEffects(noise=2.0))[0]
    (found,) = TrafficLightDetector().detect(frame)
    assert found.label == state


def test_a_light_follows_its_schedule():
    light = TrafficLight(position=[0.6, 0.0], yaw_deg=180.0, height=0.15, schedule=[[0.0, "red"], [2.0, "green"]])
    world = plain(traffic_lights=[light])
    assert TrafficLightDetector().detect(render(world, mount=LEVEL, t=1.0)[0])[0].label == "red"
    assert TrafficLightDetector().detect(render(world, mount=LEVEL, t=3.0)[0])[0].label == "green"


# -- effects and determinism ---------------------------------------------------------------------


def _busy_world() -> WorldFile:
    return plain(floor=Floor(color="grey", texture=8.0, gradient=0.3),
                 tape=[Tape(points=[[0.2, -0.3], [1.0, 0.3]], width=0.02)],
                 balls=[Ball(color="blue", position=[0.5, 0.1])])


def test_same_seed_same_frames_different_seed_different_noise():
    effects = ImageEffects(noise=3.0, exposure_drift=0.1)
    world = _busy_world()

    def frames(seed):
        cam = intrinsics(W, H, CameraMount())
        renderer = Renderer(world, cam, effects, seed)
        snap = Timeline(world).snapshot(0.5)
        return [renderer.render(camera_pose(0, 0, a, CameraMount()), snap) for a in (0.0, 0.05)]

    a, b, c = frames(1), frames(1), frames(2)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])
    clean = render(world, effects=NO_EFFECTS, seed=1)[0].astype(float)  # the same floor speckle
    residual = a[0].astype(float) - clean * (1 + 0.1 * math.sin(2 * math.pi * 0.5 / effects.exposure_period_s))
    assert 2.0 < residual[200:].std() < 4.0  # the noise asked for, on top of the drifted exposure


def test_exposure_drifts_with_time():
    world = _busy_world()
    effects = ImageEffects(noise=0.0, exposure_drift=0.2, exposure_period_s=4.0)
    peak = render(world, effects=effects, t=1.0)[0].mean()
    trough = render(world, effects=effects, t=3.0)[0].mean()
    assert peak / trough == pytest.approx(1.2 / 0.8, rel=0.03)


def test_blur_and_jpeg_change_the_frame_but_not_its_shape():
    world = _busy_world()
    sharp = render(world)[0]
    for effects in (ImageEffects(noise=0.0, blur=1.5), ImageEffects(noise=0.0, jpeg_quality=60)):
        frame = render(world, effects=effects)[0]
        assert frame.shape == (H, W, 3) and frame.dtype == np.uint8
        assert 0 < np.abs(frame.astype(int) - sharp).mean() < 6
    blurred = render(world, effects=ImageEffects(noise=0.0, blur=2.0))[0]
    assert cv2.Laplacian(blurred, cv2.CV_64F).var() < cv2.Laplacian(sharp, cv2.CV_64F).var()


def test_the_floor_texture_is_rebuilt_only_when_the_floor_changes():
    tape = Tape(points=[[0.2, 0.0], [1.0, 0.0]], name="tape", hidden=True)
    from rovi.world.model import Event
    world = plain(tape=[tape], events=[Event(at=1.0, show="tape")])
    timeline = Timeline(world)
    cam = intrinsics(W, H, CameraMount())
    renderer = Renderer(world, cam, NO_EFFECTS)
    pose = camera_pose(0, 0, 0, CameraMount())
    before = renderer.render(pose, timeline.snapshot(0.0))
    texture = renderer._floor
    renderer.render(pose, timeline.snapshot(0.5))
    assert renderer._floor is texture
    timeline.advance(1.0)
    after = renderer.render(pose, timeline.snapshot(1.0))
    assert renderer._floor is not texture
    assert LineDetector().detect(before)[0].lost and not LineDetector().detect(after)[0].lost


def test_a_grey_floor_takes_the_one_channel_warp_and_looks_the_same():
    world = _busy_world()
    cam = intrinsics(W, H, CameraMount())
    renderer = Renderer(world, cam, NO_EFFECTS)
    pose, snap = camera_pose(0.1, 0.0, 0.2, CameraMount()), Timeline(world).snapshot(0)
    grey = renderer.render(pose, snap)
    assert renderer._floor.ndim == 2
    renderer._floor = cv2.cvtColor(renderer._floor, cv2.COLOR_GRAY2BGR)
    assert np.abs(renderer.render(pose, snap).astype(int) - grey).max() <= 1


def test_coloured_tape_keeps_its_colour():
    tape = Tape(points=[[0.2, -0.5], [0.2, 0.5]], width=0.04, color="blue")
    frame = render(plain(tape=[tape]))[0]
    assert [b.color for b in _blobs(frame)] == ["blue"]


@pytest.mark.parametrize("mm_per_px", [1.0, 2.5, 5.0])
def test_tape_is_as_wide_as_its_width(mm_per_px):
    tape = Tape(points=[[0.3, -1.0], [0.3, 1.0]], width=0.03, color="black")
    frame, pose, cam, _ = render(plain(floor=Floor(color="white", mm_per_px=mm_per_px), tape=[tape]))
    column = frame[:, 320, 1].astype(float)
    white, black = float(color_bgr("white")[1]), float(color_bgr("black")[1])
    measured = np.sum((white - column) / (white - black))  # rows of tape, partial rows counted by coverage
    (_, near), (_, far) = project(np.array([[0.285, 0.0, 0.0], [0.315, 0.0, 0.0]]), pose, cam)[0]
    assert measured == pytest.approx(near - far, abs=0.5)
