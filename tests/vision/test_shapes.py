"""Shapes and circles against the scene's truth."""

import math

import numpy as np
import pytest

from rovi.vision import scene
from rovi.vision.circles import CirclesDetector
from rovi.vision.shapes import ShapesDetector, classify

SIDES = [0, 3, 4, 5, 6]
COLORS = ["red", "green", "blue", "yellow", "red"]


def polygon_scene(rng, trial):
    objs = [scene.Polygon((70 + i * 125, 110 + (trial % 3) * 120), float(rng.uniform(26, 55)), sides, COLORS[i],
                          float(rng.uniform(0, 120))) for i, sides in enumerate(SIDES)]
    return scene.Scene(objs, noise=4, blur=3, gain=float(rng.uniform(0.85, 1.15)))


def test_every_shape_class_is_named_correctly():
    rng = np.random.default_rng(11)
    detector = ShapesDetector()
    for trial in range(12):
        frame, truth = scene.render(polygon_scene(rng, trial), (640, 480), trial)
        found = detector.detect(frame)
        assert len(found) == len(truth)
        for t in truth:
            match = min(found, key=lambda d: math.dist(d.center, t.center))
            assert math.dist(match.center, t.center) < 2.0
            assert match.label == t.label, (trial, t.obj)
            assert match.sides == t.obj.sides and match.color == t.obj.color


def test_fill_ratio_separates_a_disc_from_a_hexagon():
    import cv2

    disc = np.zeros((200, 200), np.uint8)
    cv2.circle(disc, (100, 100), 60, 255, -1)
    hexagon = np.zeros((200, 200), np.uint8)
    angles = np.radians(np.arange(6) * 60)
    cv2.fillPoly(hexagon, [np.stack([100 + 60 * np.cos(angles), 100 + 60 * np.sin(angles)], 1).astype(np.int32)], 255)
    for mask, label in ((disc, "circle"), (hexagon, "hexagon")):
        contour = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0][0]
        assert classify(contour, 0.03, 0.88)[0] == label


def test_circles_found_with_radius_and_not_on_squares():
    objs = [scene.Ball((150, 150), 45, "red"), scene.Ball((420, 120), 28, "green"), scene.Ball((300, 350), 35, "yellow"),
            scene.Polygon((520, 360), 50, 4, "red", 45), scene.Polygon((110, 380), 45, 3, "green")]
    frame, truth = scene.render(scene.Scene(objs, noise=4, blur=3), (640, 480), 0)
    found = CirclesDetector().detect(frame)
    assert sorted(d.label for d in found) == ["green", "red", "yellow"]
    for t in truth[:3]:
        d = next(d for d in found if d.label == t.label)
        assert math.dist(d.center, t.center) < 3 and abs(d.radius - t.obj.radius) < 3


def test_radius_limits():
    objs = [scene.Ball((150, 150), 45, "red"), scene.Ball((420, 200), 15, "red")]
    frame, _ = scene.render(scene.Scene(objs, noise=3), (640, 480), 0)
    assert len(CirclesDetector(CirclesDetector.Params(colors=["red"])).detect(frame)) == 2
    big = CirclesDetector(CirclesDetector.Params(colors=["red"], min_radius=30)).detect(frame)
    assert [round(d.center[0] / 10) for d in big] == [15]
    small = CirclesDetector(CirclesDetector.Params(colors=["red"], max_radius=25)).detect(frame)
    assert [round(d.center[0] / 10) for d in small] == [42]


@pytest.mark.parametrize("detector", [ShapesDetector(), CirclesDetector()])
def test_grey_and_tiny_frames(detector):
    assert detector.detect(np.full((480, 640), 128, np.uint8)) == []
    assert detector.detect(np.zeros((2, 2, 3), np.uint8)) == []
