"""The colour detector's shortcuts (lookup table, grid, boxes around the grid hits) change
nothing: every blob equals the plain route's (OpenCV conversion, inRange, whole-mask cleaning
and contours), on the benchmark's frames and on the floor scenes, for several parameter sets."""

import numpy as np
import pytest

from rovi.vision import bench, floors
from rovi.vision.color import ColorDetector


@pytest.fixture(scope="module")
def frames():
    rng = np.random.default_rng(21)
    return [f for f, _ in bench.frames(12)] + [floors.floor_scene(rng)[0] for _ in range(16)]


@pytest.mark.parametrize("thresholds, params", [
    ("lab.yaml", dict(max_blobs=1, vote_frames=0)),  # the bench's seed job
    ("lab.yaml", dict(colors=list(floors.COLORS))),  # the defaults' colours on floors
    ("hiwonder.yaml", dict(colors=list(floors.COLORS), max_blobs=0, min_area=0)),  # every speck
])
def test_blobs_equal_the_whole_frame_route(frames, thresholds, params):
    detector = ColorDetector(ColorDetector.Params(thresholds=thresholds, **params))
    for i, frame in enumerate(frames):
        detector.reset()
        ours = detector.detect(frame)
        assert bench.same_blobs(ours, bench.whole_frame_blobs(detector, frame)), i
        assert ours or i >= 12  # every benchmark frame has its balls
