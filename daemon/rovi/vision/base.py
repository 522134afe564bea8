"""What every detector shares: the Detection record, the Detector base class and the registry.

A detector is a small class with typed ``Params`` (a dataclass), ``detect(frame)`` returning
a list of JSON-serialisable detections in full-frame pixel coordinates, and ``draw`` for
annotated output. Detectors register under the name the config uses (``color``, ``qr``...).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from rovi.errors import ConfigError, VisionError


@dataclass(slots=True)
class Detection:
    """One thing seen in a frame. Subclasses add the detector's own fields."""

    detector: str
    label: str
    center: tuple[float, float] | None = None
    bbox: tuple[int, int, int, int] | None = None
    confidence: float = 1.0

    def to_json(self) -> dict[str, Any]:
        return _jsonable(dataclasses.asdict(self))


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, float):
        return round(value, 3)
    return value


def as_bgr(frame: np.ndarray) -> np.ndarray:
    """Accept grey, BGR or BGRA uint8 frames; refuse anything else with a plain message."""
    if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8:
        raise VisionError("frame must be a uint8 numpy array")
    if frame.size == 0:
        raise VisionError(f"frame of shape {frame.shape} is empty")
    if frame.ndim == 3 and frame.shape[2] == 1:
        frame = frame[:, :, 0]
    if frame.ndim == 2:
        return np.ascontiguousarray(np.repeat(frame[:, :, None], 3, axis=2))
    if frame.ndim == 3 and frame.shape[2] == 3:
        return frame
    if frame.ndim == 3 and frame.shape[2] == 4:
        return np.ascontiguousarray(frame[:, :, :3])
    raise VisionError(f"frame shape {frame.shape} is not grey, BGR or BGRA")


def config_dir(locate, path: tuple[str, ...]) -> Path | None:
    """Folder of the config file ``locate`` points into, for files named relative to it."""
    if locate is None:
        return None
    name = str(locate(path)).rsplit(":", 1)[0]
    return None if not name or name.startswith("<") else Path(name).parent


class Detector:
    """Base class. Subclasses set ``name`` and ``Params`` and implement ``detect``."""

    name: ClassVar[str] = ""

    @dataclass
    class Params:
        pass

    def __init__(self, params: "Detector.Params | None" = None):
        self.params = params if params is not None else self.Params()

    @classmethod
    def from_config(cls, values: dict[str, Any], locate=None, path: tuple[str, ...] = ()) -> "Detector":
        """Build from a config mapping. Override when a parameter needs loading (thresholds files)."""
        return cls(params_from_dict(cls.Params, values, locate=locate, path=path))

    def prepare(self) -> None:
        """Do the one-off work (lookup tables) now rather than on the first frame. Building
        from config leaves it out so that ``rovi check`` stays quick; a daemon calls this at
        start-up so the first frame is not late."""

    def detect(self, frame: np.ndarray) -> list[Detection]:
        raise NotImplementedError

    def draw(self, frame: np.ndarray, detections: list[Detection]) -> np.ndarray:
        return frame


REGISTRY: dict[str, type[Detector]] = {}


def register(cls: type[Detector]) -> type[Detector]:
    """Class decorator: make a detector available under ``cls.name``."""
    REGISTRY[cls.name] = cls
    return cls


def params_from_dict(cls: type, values: dict[str, Any], where: str = "", *, locate=None,
                     path: tuple[str, ...] = ()) -> Any:
    """Build a Params dataclass from a config mapping; unknown keys and wrong types are errors.

    With ``locate`` each problem points at its own key's line; otherwise it is prefixed with
    ``where``. A ``__post_init__`` that raises ``ValueError("key: message")`` is reported at
    that key.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}

    def at(key: str | None) -> str:
        if locate is not None:
            key_path = path + ((key,) if key else ())
            return f"{locate(key_path)}: {'.'.join(key_path)}: "
        return f"{where}{key}: " if key else (f"{where.rstrip('.')}: " if where else "")

    try:
        hints = typing.get_type_hints(cls)
    except (NameError, TypeError):
        hints = {}
    problems = []
    for key, value in values.items():
        if key not in fields:
            problems.append(f"{at(key)}unknown parameter (known: {', '.join(fields)})")
        elif key in hints and (wrong := _type_problem(value, hints[key])):
            problems.append(f"{at(key)}{wrong}")
    if problems:
        raise ConfigError(problems)
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        message = str(exc)
        key, sep, rest = message.partition(": ")
        if sep and key in fields:
            raise ConfigError(f"{at(key)}{rest}") from exc
        raise ConfigError(f"{at(None)}{message}") from exc


_TYPE_WORDS = {bool: "true or false", int: "a whole number", float: "a number", str: "a string",
               list: "a list", tuple: "a list", dict: "a mapping", type(None): "null"}


def _type_problem(value: Any, hint: Any) -> str | None:
    """Why ``value`` does not fit ``hint`` (None when it does); unknown hints always fit."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        arms = typing.get_args(hint)
        if all(_type_problem(value, arm) for arm in arms):
            return f"expected {' or '.join(_TYPE_WORDS.get(typing.get_origin(a) or a, str(a)) for a in arms)}, got {value!r}"
        return None
    base = origin or hint
    if base is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif base is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif base in (list, tuple):
        if not isinstance(value, (list, tuple)):
            ok = False
        else:
            args = [a for a in typing.get_args(hint) if a is not Ellipsis]
            if base is tuple and args and Ellipsis not in typing.get_args(hint) and len(args) != len(value):
                return f"expected a list of {len(args)}, got {value!r}"
            for i, item in enumerate(value):
                arg = args[min(i, len(args) - 1)] if args else Any
                if (wrong := _type_problem(item, arg)):
                    return f"item {i}: {wrong}"
            ok = True
    elif base in (bool, str, dict, type(None)):
        ok = isinstance(value, base)
    else:
        return None
    return None if ok else f"expected {_TYPE_WORDS[base]}, got {value!r}"


def _no_location(path: tuple[str, ...]) -> str:
    return "<config>"


def build_detectors(section: dict[str, Any], locate=_no_location, path: tuple[str, ...] = ("detectors",)) -> list[Detector]:
    """Build the detectors a config's ``detectors:`` mapping names, in its order.

    Detector ``NAME`` lives in module ``rovi.vision.NAME`` (imported only when used).
    ``locate(key_path)`` returns ``file:line`` for a key path, so every problem reads
    ``file:line: detectors.color.min_area: what is wrong``. All problems are collected
    before one ConfigError is raised.
    """
    import importlib
    import importlib.util

    detectors: list[Detector] = []
    problems: list[str] = []
    for name, values in (section or {}).items():
        key = path + (str(name),)
        if name not in DETECTOR_NAMES or importlib.util.find_spec(f"rovi.vision.{name}") is None:
            problems.append(f"{locate(key)}: {'.'.join(key)}: unknown detector (known: {', '.join(known_detectors())})")
            continue
        importlib.import_module(f"rovi.vision.{name}")
        cls = REGISTRY.get(name)
        if cls is None:
            problems.append(f"{locate(key)}: {'.'.join(key)}: module does not register a detector")
            continue
        if values is None:
            values = {}
        if not isinstance(values, dict):
            problems.append(f"{locate(key)}: {'.'.join(key)}: expected a mapping of parameters")
            continue
        try:
            detectors.append(cls.from_config(values, locate, key))
        except ConfigError as exc:
            problems.extend(exc.problems)
    if problems:
        raise ConfigError(problems)
    return detectors


DETECTOR_NAMES = (
    "color", "circles", "shapes", "traffic_light", "qr", "line",
    "apriltag", "angle", "trail", "corners", "watershed",
)


def known_detectors() -> tuple[str, ...]:
    return DETECTOR_NAMES
