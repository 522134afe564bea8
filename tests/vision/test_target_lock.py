"""color_track and track follow the detector's track id (gated at 100 px), not the largest blob."""

import pytest

from rovi.config.schema import PidConfig, RobotConfig
from rovi.motion.behaviour import Env, Perception
from rovi.motion.behaviours.color_track import ColorTrack
from rovi.motion.behaviours.track import Track
from rovi.vision import scene
from rovi.vision.color import ColorDetector

ENV = Env(RobotConfig(), PidConfig())


def frames():
    """A small red ball on the left, then a bigger red ball appears on the right; then the small
    one is hidden for longer than lost_frames, so the big one is taken."""
    for i in range(16):
        objects = []
        if i < 10:
            objects.append(scene.Ball((150.0 + 2 * i, 240.0), 25.0, "red"))
        if i >= 3:
            objects.append(scene.Ball((520.0, 240.0), 60.0, "red"))
        yield scene.render(scene.Scene(objects, noise=3), (640, 480), i)[0]


@pytest.fixture(scope="module")
def seen():
    detector = ColorDetector(ColorDetector.Params(colors=["red"], vote_frames=0))
    return [Perception(t=i * 0.1, frame_t=i * 0.1, frame_size=(640, 480),
                       detections=tuple(detector.detect(frame)), vision_ok=True) for i, frame in enumerate(frames())]


def test_color_track_stays_on_its_ball_while_a_larger_one_appears(seen):
    b = ColorTrack(ColorTrack.Params(color="red", lost_frames=3), ENV)
    proposals = [b.propose(p) for p in seen]
    side = [None if prop is None else float(prop.reason.split(" at ")[1]) for prop in proposals]
    assert all(s is not None and s < -0.3 for s in side[:10])  # the small ball on the left, throughout
    assert side[10:13] == [None, None, None]  # its track is missing: no target, not the big ball
    assert side[13] is not None and side[13] > 0.3  # then the big one on the right is taken


def test_track_follows_the_same_track_id(seen):
    b = Track(Track.Params(color="red", mode="chassis", lost_frames=3), ENV)
    picked = [b._target(p) for p in seen]
    ids = [t.track_id if t is not None else None for t in picked]
    assert len(set(ids[:10])) == 1 and ids[0] is not None
    assert all(t.center[0] < 300 for t in picked[:10])
    assert ids[10:13] == [None] * 3 and ids[13] not in (None, ids[0])


def test_a_target_that_jumps_past_the_gate_is_still_followed():
    """A fast turn or a late frame moves the ball more than track_gate: the detector starts a new
    track for it, and the lock takes that one at once (the ball already in view is not taken)."""
    detector = ColorDetector(ColorDetector.Params(colors=["red"], vote_frames=0))
    b = ColorTrack(ColorTrack.Params(color="red"), ENV)
    sides = []
    for i in range(8):
        x = 200.0 if i < 4 else 340.0  # 140 px in one frame
        objects = [scene.Ball((x, 300.0), 30.0, "red")]
        if i >= 2:  # a bigger ball, already in view when ours jumps
            objects.append(scene.Ball((560.0, 100.0), 50.0, "red"))
        frame = scene.render(scene.Scene(objects, noise=3), (640, 480), i)[0]
        p = Perception(t=i * 0.1, frame_t=i * 0.1, frame_size=(640, 480),
                       detections=tuple(detector.detect(frame)), vision_ok=True)
        prop = b.propose(p)
        sides.append(None if prop is None else float(prop.reason.split(" at ")[1]))
    expected = [(200.0 - 320) / 320] * 4 + [(340.0 - 320) / 320] * 4  # ours throughout, never the big one
    assert all(s is not None and abs(s - e) < 0.02 for s, e in zip(sides, expected)), sides
