"""docs/behaviours.md lists every parameter of the behaviours it documents, with its default."""

import dataclasses
import importlib
import re
from pathlib import Path

import pytest

from rovi.motion.behaviours import _pick

DOC = Path(__file__).resolve().parents[2] / "docs" / "behaviours.md"
DOCUMENTED = ["line_follow", "track", "qr_moves", "color_warning", "color_reaction", "report", "color_track", "sonar_stop"]


def table(name: str) -> dict[str, str]:
    text = DOC.read_text()
    start = text.index(f"#### {name} parameters")
    rows = re.findall(r"^\| `(\w+)` \| `([^`]*)` \|", text[start:].split("\n\n", 2)[1], re.M)
    return dict(rows)


def default_text(f) -> str:
    value = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (int, float, list)):
        return str(value).replace("'", "")
    return ""


@pytest.mark.parametrize("name", DOCUMENTED)
def test_every_parameter_is_documented_with_its_default(name):
    cls = _pick(importlib.import_module(f"rovi.motion.behaviours.{name}"), name)
    rows = table(name)
    fields = dataclasses.fields(cls.Params)
    assert list(rows) == [f.name for f in fields]
    for f in fields:
        if default_text(f):
            assert rows[f.name] == default_text(f), f.name


def test_the_walkthrough_plugin_is_the_one_the_plugin_tests_load():
    from tests.motion.test_plugins import TAG_STOP

    assert TAG_STOP in DOC.read_text()
