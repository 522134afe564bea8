"""Colour classification and mask cleaning give exactly what OpenCV's own steps give."""

import cv2
import numpy as np
import pytest

from rovi.errors import ConfigError
from rovi.vision import masks, thresholds
from rovi.vision.thresholds import ColorRange


@pytest.fixture(scope="module")
def noise():
    return np.random.default_rng(7).integers(0, 256, (120, 160, 3), dtype=np.uint8)


@pytest.mark.parametrize("name", ["lab.yaml", "robotway.yaml", "manchester.yaml"])
def test_lookup_equals_cvtcolor_and_inrange(noise, name):
    table = thresholds.load(name)
    classifier = masks.ColorClassifier(tuple(table.colors.values()))
    converted = cv2.cvtColor(noise, cv2.COLOR_BGR2LAB if table.space == "lab" else cv2.COLOR_BGR2HSV)
    bits = classifier.bits(noise)
    for rng in table.colors.values():
        expected = cv2.inRange(converted, rng.lo, rng.hi) > 0
        assert np.array_equal(classifier.mask(bits, rng.name) > 0, expected), rng.name
        assert expected.any()


def test_hue_wrap_covers_both_ends(noise):
    red = ColorRange("red", "hsv", (170, 43, 46), (10, 255, 255))
    classifier = masks.ColorClassifier((red,))
    hsv = cv2.cvtColor(noise, cv2.COLOR_BGR2HSV)
    expected = ((hsv[..., 0] >= 170) | (hsv[..., 0] <= 10)) & (hsv[..., 1] >= 43) & (hsv[..., 2] >= 46)
    got = classifier.mask(classifier.bits(noise), "red") > 0
    assert np.array_equal(got, expected)
    assert (got & (hsv[..., 0] >= 170)).any() and (got & (hsv[..., 0] <= 10)).any()


def test_clean_region_equals_cleaning_the_whole_mask():
    rng = np.random.default_rng(3)
    for trial in range(30):
        mask = np.zeros((60, 80), np.uint8)
        for _ in range(rng.integers(0, 4)):
            cv2.circle(mask, (int(rng.integers(-5, 85)), int(rng.integers(-5, 65))), int(rng.integers(1, 15)), 255, -1)
        mask[rng.random(mask.shape) < 0.02] = 255
        for open_size, close_size in [(3, 0), (5, 3), (0, 5)]:
            whole = masks.clean(mask, open_size, close_size)
            box, x0, y0 = masks.clean_region(mask, open_size, close_size)
            rebuilt = np.zeros_like(mask)
            rebuilt[y0:y0 + box.shape[0], x0:x0 + box.shape[1]] = box
            assert np.array_equal(rebuilt, whole), (trial, open_size, close_size)


def _rebuilt(shape, region):
    box, x0, y0 = region
    whole = np.zeros(shape, np.uint8)
    whole[y0:y0 + box.shape[0], x0:x0 + box.shape[1]] = box
    return whole


@pytest.mark.parametrize("open_size, close_size, margin", [(3, 0, 0), (2, 0, 0), (4, 3, 0), (5, 0, 4), (3, 5, 2), (0, 3, 0)])
def test_colour_regions_equal_cleaning_the_whole_frame(open_size, close_size, margin):
    """Looking up only the boxes around grid hits loses nothing, at the frame edges too."""
    lab = thresholds.load("lab.yaml")
    classifier = masks.ColorClassifier(lab.select(["red", "green", "blue"]))
    rng = np.random.default_rng(11)
    paints = {"red": (0, 0, 220), "green": (0, 200, 0), "blue": (220, 0, 0)}
    for trial in range(25):
        image = np.full((90, 120, 3), 128, np.uint8)
        for _ in range(rng.integers(0, 6)):
            paint = paints[rng.choice(list(paints))]
            centre = (int(rng.integers(-8, 128)), int(rng.integers(-8, 98)))
            cv2.circle(image, centre, int(rng.integers(1, 14)), paint, -1)
        for _ in range(rng.integers(0, 4)):  # stripes too thin to survive, crossing the boxes' edges
            paint = paints[rng.choice(list(paints))]
            x, y = int(rng.integers(0, 120)), int(rng.integers(0, 90))
            thin = max(1, open_size - 1)
            if rng.random() < 0.5:
                image[:, x:x + thin] = paint
            else:
                image[y:y + thin, :] = paint
        speckle = rng.random(image.shape[:2]) < 0.03
        image[speckle] = np.array(list(paints.values()), np.uint8)[rng.integers(0, 3, int(speckle.sum()))]
        bits = classifier.bits(image)
        regions = masks.colour_regions(classifier, image, open_size, close_size, margin)
        for rng_c, region in zip(classifier.ranges, regions):
            whole = masks.clean(classifier.mask(bits, rng_c.name), open_size, close_size)
            assert np.array_equal(_rebuilt(bits.shape, region) > 0, whole > 0), (trial, rng_c.name)
            box, x0, y0 = region
            if whole.any():  # the margin asked for is there around every kept pixel
                ys, xs = np.nonzero(whole)
                assert xs.min() - x0 >= min(margin, xs.min()) and ys.min() - y0 >= min(margin, ys.min())


def test_colour_regions_cut_boxes_erode_as_the_frame_does():
    """A stripe too thin to survive the opening, lying along a box edge, must not survive it
    either because the box cut it off from its neighbours."""
    classifier = masks.ColorClassifier(thresholds.load("lab.yaml").select(["red"]))
    for along in range(70):
        for vertical in (False, True):
            image = np.full((70, 70, 3), 128, np.uint8)
            cv2.circle(image, (35, 35), 8, (0, 0, 220), -1)
            if vertical:
                image[:, along:along + 2] = (0, 0, 220)
            else:
                image[along:along + 2, :] = (0, 0, 220)
            whole = masks.clean(classifier.mask(classifier.bits(image), "red"), 3)
            region = masks.colour_regions(classifier, image, 3)[0]
            assert np.array_equal(_rebuilt(whole.shape, region) > 0, whole > 0), (along, vertical)


def test_processing_size_never_enlarges():
    assert masks.processing_size((480, 640, 3), [320, 240]) == (320, 240)
    assert masks.processing_size((240, 320, 3), [320, 240]) == (320, 240)
    assert masks.processing_size((2, 3, 3), [320, 240]) == (3, 2)
    assert masks.processing_size((720, 1280, 3), [320, 240]) == (320, 180)
    assert masks.processing_size((480, 640, 3), None) == (640, 480)


def test_too_many_colours_is_a_config_error():
    ranges = tuple(ColorRange(f"c{i}", "lab", (0, 0, 0), (255, 255, 255)) for i in range(9))
    with pytest.raises(ConfigError):
        masks.ColorClassifier(ranges)


def test_detectors_share_one_table_and_keep_exact_masks(noise):
    lab = {name: ColorRange(name, "lab", (10, 20 + i, 30), (200, 220 - i, 230)) for i, name in enumerate("abcd")}
    first = masks.ColorClassifier((lab["a"], lab["b"], lab["c"]))
    second = masks.ColorClassifier((lab["d"], lab["a"]))
    third = masks.ColorClassifier((lab["b"],))
    assert first.table is second.table is third.table  # announced before the first build
    converted = cv2.cvtColor(noise, cv2.COLOR_BGR2LAB)
    for classifier in (first, second, third):
        bits = classifier.bits(noise)
        for rng in classifier.ranges:
            assert np.array_equal(classifier.mask(bits, rng.name) > 0, cv2.inRange(converted, rng.lo, rng.hi) > 0)
    assert len({first.bit("a"), first.bit("b"), first.bit("c"), second.bit("d")}) == 4


@pytest.mark.parametrize("shape", [(90, 120), (89, 121), (91, 119), (92, 118), (240, 320)])
def test_colour_regions_see_the_thinnest_strip_along_every_edge(shape):
    """Beyond the frame's edge an erosion counts pixels as the colour, so a strip along an edge
    thinner than the opening (open // 2 + 1 at the bottom and right, open - open // 2 at the
    top and left) survives it. It holds no pixel of a grid of every open-th row started at 0
    when the last row is not on it (at 320x240 the bottom strip was lost): it must be found."""
    classifier = masks.ColorClassifier(thresholds.load("lab.yaml").select(["red"]))
    h, w = shape
    for open_size in (2, 3, 4, 5):
        far, near = open_size // 2 + 1, open_size - open_size // 2
        strips = {"bottom": (slice(h - far, h), slice(30, 70)), "right": (slice(20, 60), slice(w - far, w)),
                  "top": (slice(0, near), slice(30, 70)), "left": (slice(20, 60), slice(0, near))}
        for edge, where in strips.items():
            image = np.full((h, w, 3), 128, np.uint8)
            image[where] = (0, 0, 220)
            whole = masks.clean(classifier.mask(classifier.bits(image), "red"), open_size)
            assert whole.any(), (open_size, edge)
            region = masks.colour_regions(classifier, image, open_size)[0]
            assert np.array_equal(_rebuilt(whole.shape, region) > 0, whole > 0), (open_size, edge)


@pytest.mark.parametrize("shape, size", [
    ((480, 640), (320, 240)),  # the default, halved
    ((720, 1280), (320, 240)),  # a quarter: 320x180
    ((300, 900), (300, 100)),  # thirds
    ((481, 641), (320, 240)),  # no whole-number factor: OpenCV itself
    ((480, 640), (640, 480)),  # no shrink at all
    ((7, 9), (3, 2)),  # tiny
])
def test_shrink_equals_opencv_nearest_resize_then_blur(shape, size):
    rng = np.random.default_rng(sum(shape))
    image = rng.integers(0, 256, (*shape, 3), dtype=np.uint8)
    pw, ph = masks.processing_size(image.shape, size)

    def nearest(img):
        return cv2.resize(np.ascontiguousarray(img), (pw, ph), interpolation=cv2.INTER_NEAREST)

    assert np.array_equal(masks.shrink(image, size).image, nearest(image))
    assert np.array_equal(masks.shrink(image, size, blur=3).image, cv2.GaussianBlur(nearest(image), (3, 3), 3))
    view = image[:, ::-1]  # a strided view: OpenCV's own route
    assert np.array_equal(masks.shrink(view, size).image, nearest(view))


def test_the_default_shrink_takes_the_word_copy():
    """640x480 to 320x240 is what the colour detectors do by default: it must not quietly fall back
    to OpenCV's per-pixel copy (the once-per-size check of OpenCV's rounding would allow that)."""
    assert masks._words_resize(480, 640, 240, 320)
    assert not masks._words_resize(481, 641, 240, 320)
