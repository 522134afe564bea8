"""One validation path for detector parameters: opt() ranges, kernels and sizes, the same for a
config file and for Params made in code."""

import importlib
import math

import pytest

from rovi.config.loader import parse_text
from rovi.errors import ConfigError
from rovi.vision.base import DETECTOR_NAMES, REGISTRY, DetectorParams, build_detectors

OWN_CHECKS = {"apriltag", "qr"}  # their parameters keep their own checks (not this module's)


def _problems(text: str) -> list[str]:
    src = parse_text(text, "robot.yaml")
    with pytest.raises(ConfigError) as err:
        build_detectors(src.data["detectors"], src.locate)
    return err.value.problems


def test_an_even_watershed_blur_is_refused_at_its_line():
    # before: accepted by validation, then cv2.GaussianBlur raised on the first frame
    assert _problems("detectors:\n  watershed:\n    blur: 4\n") == [
        "robot.yaml:3: detectors.watershed.blur: must be 0 or an odd kernel size, not 4"]


@pytest.mark.parametrize("name", [n for n in DETECTOR_NAMES if n not in OWN_CHECKS])
def test_every_detector_checks_kernels_ranges_and_nan_the_same_way(name):
    importlib.import_module(f"rovi.vision.{name}")
    cls = REGISTRY[name]
    assert issubclass(cls.Params, DetectorParams)
    fields = vars(cls.Params())
    if "blur" in fields:
        assert _problems(f"detectors:\n  {name}:\n    blur: 4\n") == [
            f"robot.yaml:3: detectors.{name}.blur: must be 0 or an odd kernel size, not 4"]
        with pytest.raises(ValueError, match="blur: must be 0 or an odd kernel size"):
            cls.Params(blur=6)  # made in code: the same rule
    if "min_area" in fields:
        assert _problems(f"detectors:\n  {name}:\n    min_area: .nan\n") == [
            f"robot.yaml:3: detectors.{name}.min_area: is not a number (nan)"]
        with pytest.raises(ValueError, match="min_area"):
            cls.Params(min_area=math.nan)
    if "size" in fields:
        assert _problems(f"detectors:\n  {name}:\n    size: [320, 0]\n") == [
            f"robot.yaml:3: detectors.{name}.size.1: 0 is out of range (1..100000)"]


def test_all_problems_of_one_detector_are_listed_together():
    problems = _problems("detectors:\n  circles:\n    blur: 2\n    min_dist: -1\n    method: fast\n")
    assert problems == [
        "robot.yaml:3: detectors.circles.blur: must be 0 or an odd kernel size, not 2",
        "robot.yaml:4: detectors.circles.min_dist: -1.0 is out of range (>= 1e-06)",
        "robot.yaml:5: detectors.circles.method: must be one of alt, gradient (got 'fast')",
    ]
    # rules across fields run once every field is valid
    assert _problems("detectors:\n  circles:\n    min_radius: 20\n    max_radius: 10\n") == [
        "robot.yaml:4: detectors.circles.max_radius: must be 0 (no limit) or at least min_radius"]
