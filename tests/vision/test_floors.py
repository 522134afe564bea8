"""Colour defaults on grey textured floors (gradient, noise, JPEG q85), against drawn truth.

Target (issue 12): every colour found with its centre within 3 px in >= 95 % of cases and at
most 1 false blob per 10 images, with the default config. The Hiwonder table is the baseline
that fails it (false blue on cool greys, saturated sRGB blue missed). The same figures are in
``rovi bench vision --json`` as ``floor_colour`` / ``floor_colour_hiwonder``.
"""

import numpy as np

from rovi.vision import floors, thresholds
from rovi.vision.color import ColorDetector


# both made before either classifies a pixel: their eight colours share one lookup table
DEFAULT = floors.default_detector()
HIWONDER = ColorDetector(ColorDetector.Params(thresholds="hiwonder.yaml", colors=list(floors.COLORS)))


def test_default_thresholds_meet_the_floor_target():
    figures = floors.score(DEFAULT, count=60)  # rovi bench vision: the same on 100
    print("floor_colour", figures)
    assert figures["balls"] > 100 and set(figures["found_by_color"]) == {"red", "green", "blue", "yellow"}
    assert all(share >= 0.95 for share in figures["found_by_color"].values()), figures
    assert figures["false_blobs_per_image"] <= 0.1, figures


def test_the_hiwonder_table_is_the_baseline_that_misses_it():
    figures = floors.score(HIWONDER, count=20)
    print("floor_colour_hiwonder", figures)
    assert figures["found_by_color"]["blue"] < 0.95 or figures["false_blobs_per_image"] > 0.1


def test_saturated_srgb_blue_is_blue_and_grey_is_no_colour():
    lab = thresholds.load("lab.yaml")
    detector = DEFAULT
    table, names = detector.classifier.table, detector.classifier.names

    def colours(b, g, r):
        bits = int(table[r << 16 | g << 8 | b])
        return [n for n in names if bits & detector.classifier.bit(n)]

    assert colours(200, 60, 0) == ["blue"]
    assert colours(0, 255, 255) == ["yellow"]  # not green as well
    rng = np.random.default_rng(3)
    for level in range(30, 240, 10):  # greys with a cast of up to 10 levels per channel
        for cast in rng.integers(-10, 11, (8, 3)):
            b, g, r = (int(np.clip(level + c, 0, 255)) for c in cast)
            assert colours(b, g, r) == [], (b, g, r)
    assert lab.space == "lab"


def test_scenes_are_deterministic_and_truth_is_inside_the_frame():
    a, truth_a = floors.floor_scene(np.random.default_rng(5))
    b, truth_b = floors.floor_scene(np.random.default_rng(5))
    assert np.array_equal(a, b) and truth_a == truth_b
    for t in truth_a:
        assert 18 <= t.radius <= 60 and t.radius <= t.center[0] <= 640 - t.radius
