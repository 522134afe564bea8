"""NaN compares false with every bound, so a range check alone lets it through: it is refused by name."""

import pytest

from rovi.config import load_text
from rovi.errors import ConfigError


@pytest.mark.parametrize("text,where", [
    ("camera: {fps: .nan}\n", "c.yaml:1: camera.fps: is not a number (nan)"),
    ("robot: {wheel_radius_m: .nan}\n", "c.yaml:1: robot.wheel_radius_m: is not a number (nan)"),
    ("pid:\n  heading: {kp: .nan}\n", "c.yaml:2: pid.heading.kp: is not a number (nan)"),
    ("stats: {interval_s: .NaN}\n", "c.yaml:1: stats.interval_s: is not a number (nan)"),
])
def test_nan_is_refused_where_a_number_is_read(text, where):
    with pytest.raises(ConfigError) as err:
        load_text(text, "c.yaml")
    assert where in err.value.problems
