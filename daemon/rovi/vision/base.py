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

from rovi.config.fields import Context, convert, opt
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


# Annotation style. The widths and text sizes every draw() uses were chosen on 640x480 frames; a
# 4000x3000 photo needs them 6x larger to read the same, so they scale with the longer side.
STYLE_SIDE = 640  # the longer side at which Style.px(n) == n
LABEL_FONT = 0.5  # Hershey simplex scale of a label at STYLE_SIDE
Rect = tuple[int, int, int, int]  # x, y, w, h in image pixels


@dataclass(frozen=True, slots=True)
class Style:
    """Line widths, radii and text sizes for annotating one image: ``px(n)`` is ``n`` on a frame
    whose longer side is 640 px, proportionally more on a larger one, never less than ``n``."""

    scale: float = 1.0

    @classmethod
    def of(cls, image: np.ndarray) -> "Style":
        h, w = image.shape[:2]
        return cls(max(1.0, max(w, h) / STYLE_SIDE))

    def px(self, base: float) -> int:
        return max(round(base), round(base * self.scale))

    def font(self, base: float = LABEL_FONT) -> float:
        return base * self.scale


# Where the labels of an annotated image are, by id() of the image: draw() calls chain through
# the image alone (draw(draw(frame, a), b)), so the layout rides along with it for the next
# detector's labels to keep clear of. An entry goes when its image is freed.
_LABELS: dict[int, list[tuple[str, Rect]]] = {}


def canvas(frame: np.ndarray) -> np.ndarray:
    """A BGR copy of ``frame`` for draw() to mark, which keeps the labels already on ``frame``."""
    out = as_bgr(frame).copy()
    earlier = _LABELS.get(id(frame))
    if earlier:
        _labels_of(out).extend(earlier)
    return out


def labels_on(image: np.ndarray) -> list[tuple[str, Rect]]:
    """``(detector, box)`` of every label put on ``image`` (and the images it was drawn from)."""
    return list(_LABELS.get(id(image), ()))


def _labels_of(image: np.ndarray) -> list[tuple[str, Rect]]:
    key = id(image)
    if key not in _LABELS:
        import weakref

        _LABELS[key] = []
        weakref.finalize(image, _LABELS.pop, key, None)
    return _LABELS[key]


def put_label(out: np.ndarray, detector: str, text: str, colour: tuple[int, int, int] = (255, 255, 255),
              near: Rect | tuple[float, float] | None = None) -> Rect:
    """Write ``detector: text`` on a box filled with ``colour`` beside ``near`` (a detection's
    bbox or a point), or in the status column at the top left when there is nothing to point
    at; inside the image and clear of every label already on it. Returns the box."""
    import cv2

    style = Style.of(out)
    h, w = out.shape[:2]
    words = f"{detector}: {text}" if text else detector
    scale, thick, pad = style.font(), style.px(1), style.px(3)
    tw = cv2.getTextSize(words, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)[0][0]
    (_, th), base = cv2.getTextSize("Hg", cv2.FONT_HERSHEY_SIMPLEX, scale, thick)  # one height for every label
    size = (tw + 2 * pad, th + base + 2 * pad)
    if near is not None and len(near) == 2:
        r = style.px(4)
        near = (round(near[0]) - r, round(near[1]) - r, 2 * r, 2 * r)
    placed = _labels_of(out)
    box = _place(size, near, [b for _, b in placed], (w, h), style.px(2))
    x, y, bw, bh = box
    cv2.rectangle(out, (x, y), (x + bw - 1, y + bh - 1), colour, -1)
    ink = (0, 0, 0) if 0.114 * colour[0] + 0.587 * colour[1] + 0.299 * colour[2] > 140 else (255, 255, 255)
    cv2.putText(out, words, (x + pad, y + pad + th), cv2.FONT_HERSHEY_SIMPLEX, scale, ink, thick, cv2.LINE_AA)
    placed.append((detector, box))
    return box


def _place(size: tuple[int, int], near: Rect | None, taken: list[Rect], image: tuple[int, int], gap: int) -> Rect:
    """The free spot for a box of ``size`` nearest ``near``: above it, below it, beside it, then
    rows further out, each kept inside the image; with no ``near``, the highest free spot of
    the status column down the left edge."""
    bw, bh = size
    w, h = image
    if near is None:
        spots = [(gap, y) for y in sorted({gap, *(t[1] + t[3] + gap for t in taken)})]
    else:
        near = x, y, nw, nh = tuple(round(v) for v in near)
        step, rows = bh + gap, 1 + h // (bh + gap)
        spots = []
        for k in range(rows):  # ring k: k rows further out; within a ring, above before below before beside
            spots += [(x, y - bh - gap - k * step), (x, y + nh + gap + k * step)]
            spots += [(sx, y + j * step) for j in (k, -k) for sx in (x + nw + gap, x - bw - gap)]
    boxes = [(min(max(0, sx), max(0, w - bw)), min(max(0, sy), max(0, h - bh)), bw, bh) for sx, sy in spots]
    if near is not None:
        boxes.sort(key=lambda b: _gap(b, near))  # stable: the order above breaks ties

    def clear(box: Rect, of: list[Rect]) -> bool:
        return not any(_overlap(box, other) for other in of)

    for box in boxes:  # a spot that hides neither an earlier label nor the thing it names
        if clear(box, taken + ([near] if near is not None else [])):
            return box
    for box in boxes:
        if clear(box, taken):
            return box
    return boxes[0]


def _gap(a: Rect, b: Rect) -> int:
    return max(0, b[0] - (a[0] + a[2]), a[0] - (b[0] + b[2]), b[1] - (a[1] + a[3]), a[1] - (b[1] + b[3]))


def _overlap(a: Rect, b: Rect) -> bool:
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


def config_dir(locate, path: tuple[str, ...]) -> Path | None:
    """Folder of the config file ``locate`` points into, for files named relative to it."""
    if locate is None:
        return None
    name = str(locate(path)).rsplit(":", 1)[0]
    return None if not name or name.startswith("<") else Path(name).parent


class ParamProblems(ConfigError):
    """Every ``(key, message)`` wrong with a detector's parameters, raised when they are built
    (``pairs``); ``params_from_dict`` turns them into ``file:line: key: message`` problems."""

    def __init__(self, pairs: list[tuple[str, str]]):
        super().__init__([f"{k}: {m}" for k, m in pairs])
        self.pairs = pairs


class _Collect(Context):
    """A config Context that keeps ``(key, message)`` pairs: the location is added by whoever
    built the parameters (``params_from_dict`` knows the config lines, direct callers do not)."""

    def __init__(self) -> None:
        super().__init__(lambda path: "", Path("."))
        self.pairs: list[tuple[str, str]] = []

    def problem(self, path, message: str) -> None:
        self.pairs.append((".".join(str(k) for k in path), message))


def kernel(default: int, doc: str = "") -> Any:
    """A filter kernel size in pixels: 0 (off) or an odd number, as OpenCV's blurs need."""
    return dataclasses.field(default=default, metadata={"lo": 0, "hi": 255, "path": None, "doc": doc, "odd": True})


def size_field(default: list[int] | None, doc: str = "processing size [w, h] in px; [] = full frame") -> Any:
    """A processing size ``[w, h]`` (``[]`` or null = the full frame)."""
    return dataclasses.field(default_factory=lambda: None if default is None else list(default),
                             metadata={"lo": 1, "hi": 100000, "path": None, "doc": doc, "pair": True})


def check_params(params: Any) -> list[tuple[str, str]]:
    """What is wrong with a Params instance, as ``(key, message)`` pairs.

    The one validation path of every detector: each field goes through the config's own
    converter (types, NaN, the ``opt(lo=, hi=)`` ranges), then the kernel and size rules that
    ``kernel``/``size_field`` mark, then the class's ``validate()`` for rules across fields.
    """
    ctx = _Collect()
    try:
        hints = typing.get_type_hints(type(params))
    except (NameError, TypeError):
        hints = {}
    for f in dataclasses.fields(params):
        value, meta = getattr(params, f.name), dict(f.metadata)
        if f.name in hints:
            convert(hints[f.name], value, (f.name,), ctx, meta)
        if ctx.pairs and ctx.pairs[-1][0].split(".")[0] == f.name:
            continue
        if meta.get("odd") and isinstance(value, int) and value and value % 2 == 0:
            ctx.problem((f.name,), f"must be 0 or an odd kernel size, not {value}")
        if meta.get("pair") and value and len(value) != 2:
            ctx.problem((f.name,), f"expected [width, height] in pixels, got {value!r}")
    if not ctx.pairs:
        ctx.pairs.extend(params.validate())
    return ctx.pairs


@dataclass
class DetectorParams:
    """Base of detector parameters: building one checks it (``check_params``), so a detector
    made in code and one made from a config file are held to the same rules."""

    def __post_init__(self) -> None:
        problems = check_params(self)
        if problems:
            raise ParamProblems(problems)

    def validate(self) -> list[tuple[str, str]]:
        """Rules across fields, as ``(key, message)`` pairs; runs once every field is valid."""
        return []


@dataclass
class ColorParams(DetectorParams):
    """What every thresholds-based detector takes besides its colour names (``colors`` or
    ``color``, declared by each detector with its own default)."""

    thresholds: str = opt("lab.yaml", doc="thresholds file: next to the config, or a shipped set")
    space: str | None = opt(None, doc="lab or hsv; must match the file's space when given")
    blur: int = kernel(3, "Gaussian kernel before thresholding (px, odd); 0 = off")
    open: int = opt(3, lo=0, hi=255, doc="opening square (px): removes specks; 0 = off")
    min_area: float = opt(200.0, lo=0.0, doc="full-frame px^2 a blob must exceed")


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

    def reset(self) -> None:
        """Forget what earlier frames left behind (tracks, votes, trails, a picked colour): the
        next frame is seen as the first of a new stream. Stateless detectors have nothing to do."""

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

    def at_nested(dotted_key: str) -> str:
        """``at`` for a key inside a field (``size.1``, ``hues.red``): the line of that item."""
        if locate is None:
            return at(dotted_key)
        key_path = path + tuple(int(k) if k.isdigit() else k for k in dotted_key.split("."))
        try:
            where_at = locate(key_path)
        except (KeyError, IndexError, TypeError):
            where_at = locate(path + (dotted_key.split(".")[0],))
        return f"{where_at}: {'.'.join(str(k) for k in key_path)}: "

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
    except ParamProblems as exc:
        raise ConfigError([f"{at_nested(key)}{message}" for key, message in exc.pairs]) from None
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
