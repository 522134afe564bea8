"""The marker renderer's truth agrees with the camera model and refuses impossible scenes."""

import numpy as np
import pytest

from rovi.errors import VisionError
from rovi.vision.scene_markers import Camera, Marker, facing_pose, qr_bitmap, render


def test_square_on_marker_projects_to_a_centred_square():
    camera = Camera()
    frame, (truth,) = render([Marker("qr", "centre", 0.1, *facing_pose(0, 0, 1.0))], camera)
    # 0.1 m at 1 m with f = 600 px is 60 px across, centred on the principal point.
    assert truth.center == pytest.approx((camera.cx, camera.cy))
    assert np.allclose(truth.corners, [[289.5, 209.5], [349.5, 209.5], [349.5, 269.5], [289.5, 269.5]])
    assert truth.distance == pytest.approx(1.0)
    # Inside the symbol's top-left finder the frame is black; outside the quiet zone the background.
    assert frame[212, 292].max() < 40 and frame[10, 10].tolist() == [170, 170, 170]


def test_positive_roll_turns_the_marker_counter_clockwise_as_the_camera_sees_it():
    _, (truth,) = render([Marker("apriltag", 1, 0.1, *facing_pose(0, 0, 1.0, roll_deg=90))], Camera())
    top_left = truth.corners[0]
    assert top_left[0] < truth.center[0] and top_left[1] > truth.center[1]  # now at the bottom left


def test_noise_is_seeded_and_bounded():
    markers = [Marker("apriltag", 2, 0.05, *facing_pose(0, 0, 0.5))]
    a, _ = render(markers, Camera(), noise_sigma=5, seed=3)
    b, _ = render(markers, Camera(), noise_sigma=5, seed=3)
    c, _ = render(markers, Camera(), noise_sigma=5, seed=4)
    assert np.array_equal(a, b) and not np.array_equal(a, c) and a.dtype == np.uint8


def test_qr_bitmap_has_a_quiet_zone():
    bitmap, modules = qr_bitmap("hello")
    assert modules == 21 and bitmap.shape == (29, 29)
    assert bitmap[:4].min() == 255 and bitmap[4, 4] == 0


@pytest.mark.parametrize("marker, needle", [
    (Marker("qr", "x", 0.1, *facing_pose(0, 0, -1.0)), "behind the camera"),
    (Marker("barcode", "x", 0.1, *facing_pose(0, 0, 1.0)), "unknown marker kind"),
    (Marker("apriltag", 3, 0.1, *facing_pose(0, 0, 1.0), family="tag99"), "unknown tag family"),
])
def test_impossible_scenes_are_refused(marker, needle):
    with pytest.raises(VisionError, match=needle):
        render([marker], Camera())
