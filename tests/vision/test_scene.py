"""The scene generator: deterministic, truthful, and its camera effects do what they say."""

import numpy as np

from rovi.vision import scene


def _busy(**kw):
    return scene.Scene([scene.Ball((100.5, 80.25), 30, "red"), scene.Polygon((400, 300), 50, 5, "blue", 12),
                        scene.LineTrack(15, 300), scene.TrafficLight((560, 200), "green")], **kw)


def test_same_seed_same_frame_other_seed_other_noise():
    a, truth_a = scene.render(_busy(noise=5), (320, 240), rng=3)
    b, _ = scene.render(_busy(noise=5), (320, 240), rng=3)
    c, _ = scene.render(_busy(noise=5), (320, 240), rng=4)
    assert a.shape == (240, 320, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_truth_describes_what_was_drawn():
    frame, truth = scene.render(_busy(), (640, 480), rng=0)
    ball, poly, line, light = truth
    assert (ball.label, ball.center, ball.bbox) == ("red", (100.5, 80.25), (70.5, 50.25, 60, 60))
    assert tuple(frame[80, 100]) == scene.PALETTE["red"]
    assert poly.label == "pentagon" and tuple(frame[300, 400]) == scene.PALETTE["blue"]
    assert light.label == "green" and light.center == (560, 200 + 2.5 * 18)
    x = line.obj.x_at(400, (640, 480))
    assert abs(x - (300 + 80 * np.tan(np.radians(15)))) < 1e-9
    assert tuple(frame[400, round(x)]) == scene.PALETTE["black"]


def test_gain_scales_and_blur_softens():
    base, _ = scene.render(scene.Scene([scene.Ball((50, 50), 20, "white")], background=(100, 100, 100)), (100, 100))
    bright, _ = scene.render(scene.Scene([scene.Ball((50, 50), 20, "white")], background=(100, 100, 100), gain=1.4), (100, 100))
    soft, _ = scene.render(scene.Scene([scene.Ball((50, 50), 20, "white")], background=(100, 100, 100), blur=9), (100, 100))
    assert bright[5, 5, 0] == 140 and bright[50, 50, 0] == 255
    assert len(np.unique(soft[50, 20:40, 0])) > len(np.unique(base[50, 20:40, 0]))


def test_moving_ball_steps_and_bounces():
    scenes = list(scene.moving_ball(120, start=(600, 240), velocity=(10, 0), radius=30))
    xs = [s.objects[-1].center[0] for s in scenes]
    assert xs[:3] == [600, 610, 620]
    assert max(xs) <= 640 and min(xs) >= 0 and xs[10] < xs[5]
