"""Traffic light state across lighting gains 0.6-1.4, next to balls of the lamp colours."""

import math

import numpy as np
import pytest

from rovi.vision import scene
from rovi.vision.traffic_light import TrafficLightDetector

DISTRACTORS = [scene.Ball((520, 100), 30, "red"), scene.Ball((100, 380), 25, "green"), scene.Ball((560, 400), 25, "yellow")]


@pytest.mark.parametrize("gain", [0.6, 0.8, 1.0, 1.2, 1.4])
@pytest.mark.parametrize("state", ["red", "yellow", "green", "off"])
def test_state_correct_across_gains(gain, state):
    detector = TrafficLightDetector()
    for lamp_radius, centre in ((10, (300, 240)), (22, (200, 250))):
        light = scene.TrafficLight(centre, state, lamp_radius)
        frame, truth = scene.render(scene.Scene([light, *DISTRACTORS], noise=4, blur=3, gain=gain), (640, 480), 1)
        found = detector.detect(frame)
        assert len(found) == 1
        assert found[0].label == state
        if state != "off":
            assert math.dist(found[0].center, truth[0].center) < 3
            assert 0.5 < found[0].confidence <= 1.0


def test_without_the_housing_check_painted_balls_win():
    frame, _ = scene.render(scene.Scene([scene.TrafficLight((300, 240), "green", 10), *DISTRACTORS], noise=4), (640, 480))
    assert TrafficLightDetector().detect(frame)[0].label == "green"
    assert TrafficLightDetector(TrafficLightDetector.Params(dark_ring=0)).detect(frame)[0].label == "red"


def test_grey_bgra_and_tiny_frames():
    assert TrafficLightDetector().detect(np.full((480, 640), 90, np.uint8))[0].label == "off"
    frame, _ = scene.render(scene.Scene([scene.TrafficLight((300, 240), "yellow")]), (640, 480))
    bgra = np.dstack([frame, np.full(frame.shape[:2], 255, np.uint8)])
    assert TrafficLightDetector().detect(bgra)[0].label == "yellow"
    assert TrafficLightDetector().detect(np.zeros((1, 2, 3), np.uint8))[0].label == "off"
