"""Shapes as the courses teach them: greyscale thresholding, named quadrilaterals, no slivers;
circles that are not hexagons; a greyscale frame to a colour detector warns once."""

import logging
import math

import cv2
import numpy as np

from rovi.vision import scene
from rovi.vision.circles import CirclesDetector
from rovi.vision.color import ColorDetector
from rovi.vision.shapes import ShapesDetector


# made before any of them classifies a pixel, so one lookup table (built once) holds all their colours
SHAPES = ShapesDetector()
WARN_COLOURS = ["red", "blue"]
QUIET = ColorDetector(ColorDetector.Params(colors=["black"], vote_frames=0))


def jpeg(frame, quality=85):
    return cv2.imdecode(cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, quality])[1], cv2.IMREAD_UNCHANGED)


def course_sheet(shape_color="black", paper="white"):
    """The shape exercise's sheet: a triangle, square, pentagon, hexagon, disc and a rectangle."""
    objs = [scene.Polygon((100 + i * 110, 150), 45, sides, shape_color, 10) for i, sides in enumerate([3, 4, 5, 6, 0])]
    frame, truth = scene.render(scene.Scene(objs, background=paper, noise=3, blur=3), (640, 480), 1)
    cv2.rectangle(frame, (220, 320), (420, 400), scene.bgr(shape_color), -1, cv2.LINE_AA)
    return frame, [(t.label, t.center) for t in truth] + [("quadrilateral", (320.0, 360.0))]


def _named(found):
    return sorted((d.label, d.shape, d.color, round(d.center[0] / 10), round(d.center[1] / 10)) for d in found)


EXPECTED_SHAPES = ["circle", "hexagon", "pentagon", "rectangle", "square", "triangle"]


def test_default_config_finds_black_shapes_on_white_paper_and_names_them():
    # before: nothing (the default colours are red/green/blue/yellow)
    frame, truth = course_sheet()
    found = SHAPES.detect(jpeg(frame))
    assert sorted(d.shape for d in found) == EXPECTED_SHAPES
    assert {d.color for d in found} == {"dark"}
    for label, center in truth:
        match = min(found, key=lambda d: math.dist(d.center, center))
        assert match.label == label and math.dist(match.center, center) < 2.0
    # the same sheet as a greyscale image, and light shapes on dark paper at the course's fixed 127
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    assert _named(SHAPES.detect(grey)) == _named(found)
    inverted = ShapesDetector(ShapesDetector.Params(grey_threshold=127)).detect(255 - grey)
    assert sorted(d.shape for d in inverted) == EXPECTED_SHAPES and {d.color for d in inverted} == {"light"}
    assert ShapesDetector(ShapesDetector.Params(grey="off")).detect(frame) == []


def test_coloured_shapes_on_paper_are_named_once_by_their_colour():
    frame, _ = course_sheet("red")
    frame[300:420, 40:160] = scene.bgr("black")  # and one black square among them
    found = SHAPES.detect(jpeg(frame))
    assert sorted(d.shape for d in found if d.color == "red") == EXPECTED_SHAPES
    assert [(d.shape, d.color) for d in found if d.color != "red"] == [("square", "dark")]


def test_slivers_are_not_shapes():
    frame = np.full((480, 640, 3), 255, np.uint8)
    cv2.fillPoly(frame, [np.array([(60, 100), (600, 106), (600, 94)], np.int32)], (0, 0, 255))  # fill ~0.005
    cv2.fillPoly(frame, [np.array([(300, 200), (400, 380), (200, 380)], np.int32)], (0, 0, 255))
    found = ShapesDetector(ShapesDetector.Params(grey="off")).detect(jpeg(frame))
    assert [(d.label, round(d.center[1] / 10)) for d in found] == [("triangle", 32)]
    assert found[0].fill > 0.3 and found[0].solidity > 0.95


def test_a_yellow_hexagon_is_not_a_circle():
    # before: circles reported the hexagon as a circle of radius 63
    for rotation in (0, 15, 30):
        objs = [scene.Polygon((220, 240), 63, 6, "yellow", rotation), scene.Ball((480, 240), 55, "yellow")]
        frame, _ = scene.render(scene.Scene(objs, noise=4, blur=3), (640, 480), rotation)
        found = CirclesDetector().detect(frame)
        assert [(round(d.center[0] / 10), round(d.radius / 5)) for d in found] == [(48, 11)], rotation


def test_a_greyscale_frame_to_a_colour_detector_warns_once(caplog):
    grey = np.full((240, 320), 128, np.uint8)
    detector = ColorDetector(ColorDetector.Params(colors=WARN_COLOURS, vote_frames=0))
    with caplog.at_level(logging.WARNING, logger="rovi.vision"):
        assert detector.detect(grey) == [] and detector.detect(grey) == []
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "greyscale" in warnings[0] and "red, blue" in warnings[0]
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="rovi.vision"):
        detector.detect(np.full((240, 320, 3), 128, np.uint8))  # a colour frame: nothing to say
    assert not caplog.records


def test_a_greyscale_frame_is_fine_for_colours_grey_can_show(caplog):
    with caplog.at_level(logging.WARNING, logger="rovi.vision"):
        QUIET.detect(np.zeros((240, 320), np.uint8))
    assert not caplog.records
