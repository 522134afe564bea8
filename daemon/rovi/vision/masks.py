"""Colour masks shared by the colour-based detectors: shrink, blur, classify, clean.

Classifying pixels goes through a lookup table: for every 24-bit BGR value it holds a bit per
colour (up to eight, shared between detectors), computed once with OpenCV's own LAB/HSV
conversion and ``inRange``. A frame then costs one table lookup for all its colours instead of a LAB
conversion (the dearest step of the seed pipeline) plus an ``inRange`` per colour, and the
masks are bit-for-bit those of the seed's ``cvtColor`` + ``inRange``.
"""

from __future__ import annotations

import functools
import threading
import types
import weakref
from collections import deque
from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np

from rovi.errors import ConfigError
from rovi.vision import thresholds
from rovi.vision.base import Detector, params_from_dict
from rovi.vision.thresholds import MAX_COLORS, ColorRange

_CONVERSION = {"lab": cv2.COLOR_BGR2LAB, "hsv": cv2.COLOR_BGR2HSV}


def _build(ranges: tuple[ColorRange, ...]) -> np.ndarray:
    """Bit i of ``table[r << 16 | g << 8 | b]`` says whether that BGR value is colour i."""
    table = np.zeros(1 << 24, np.uint8)
    b = np.arange(256, dtype=np.uint8)
    g = np.arange(256, dtype=np.uint8)
    step = 16  # red values per chunk: keeps the conversion buffers near 3 MB
    for r0 in range(0, 256, step):
        r = np.arange(r0, r0 + step, dtype=np.uint8)
        block = np.empty((step * 256, 256, 3), np.uint8)
        block[..., 0] = b[None, :]
        block[..., 1] = np.tile(g, step)[:, None]
        block[..., 2] = np.repeat(r, 256)[:, None]
        out = table[r0 << 16:(r0 + step) << 16].reshape(step * 256, 256)
        converted = {space: cv2.cvtColor(block, _CONVERSION[space]) for space in {r.space for r in ranges}}
        for bit, rng in enumerate(ranges):
            out |= in_range(converted[rng.space], rng) & np.uint8(1 << bit)
    table.flags.writeable = False
    return table


class _Tables:
    """Lookup tables shared between classifiers (16 MB each, so one per detector would add up).

    Classifiers announce their colours when made; the first one to need a table gets one
    holding its colours plus as many announced others as fit in eight bits, so the
    detectors of one config usually share a single table. A table lives as long as a
    classifier uses it, and the last two built stay for detectors made again (tests,
    ``rovi detect`` runs).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._wanted: deque[ColorRange] = deque(maxlen=64)
        self._built: list[tuple[tuple[ColorRange, ...], weakref.ref]] = []
        self._recent: deque[np.ndarray] = deque(maxlen=2)

    def announce(self, ranges: tuple[ColorRange, ...]) -> None:
        with self._lock:
            self._wanted.extend(r for r in ranges if r not in self._wanted)

    def get(self, ranges: tuple[ColorRange, ...]) -> tuple[np.ndarray, dict[ColorRange, int]]:
        """A table covering ``ranges`` and the bit of each range in it."""
        with self._lock:
            self._built = [(have, ref) for have, ref in self._built if ref() is not None]
            for have, ref in self._built:
                table = ref()
                if table is not None and set(ranges) <= set(have):
                    return table, {r: have.index(r) for r in ranges}
            union = list(dict.fromkeys(ranges))
            for r in reversed(self._wanted):  # the most recently announced first
                if len(union) == MAX_COLORS:
                    break
                if r not in union:
                    union.append(r)
            table = _build(tuple(union))
            self._built.append((tuple(union), weakref.ref(table)))
            self._recent.append(table)
            return table, {r: union.index(r) for r in ranges}


_TABLES = _Tables()


def in_range(converted: np.ndarray, rng: ColorRange) -> np.ndarray:
    """``cv2.inRange`` for one colour (0/255), with the HSV hue wrap handled."""
    if not rng.wraps:
        return cv2.inRange(converted, rng.lo, rng.hi)
    upper = cv2.inRange(converted, rng.lo, (180, rng.hi[1], rng.hi[2]))
    lower = cv2.inRange(converted, (0, rng.lo[1], rng.lo[2]), rng.hi)
    return cv2.bitwise_or(upper, lower)


class ColorClassifier:
    """Per-pixel colour bits for a fixed selection of colour ranges (at most eight)."""

    def __init__(self, ranges: tuple[ColorRange, ...] | list[ColorRange]):
        ranges = tuple(ranges)
        if not 0 < len(ranges) <= MAX_COLORS:
            raise ConfigError(f"between 1 and {MAX_COLORS} colours per detector, not {len(ranges)}")
        self.ranges = ranges
        self.names = tuple(r.name for r in ranges)
        self._table: np.ndarray | None = None
        self._bits: dict[str, int] = {}
        _TABLES.announce(ranges)

    def _load(self) -> np.ndarray:
        if self._table is None:  # built on first use so that config checks stay fast
            table, bits = _TABLES.get(self.ranges)
            self._bits = {r.name: 1 << bit for r, bit in bits.items()}
            self._table = table
        return self._table

    @property
    def table(self) -> np.ndarray:
        return self._load()

    def prepare(self) -> None:
        """Build (or find) the lookup table now."""
        self._load()

    def bit(self, name: str) -> int:
        """The value of colour ``name``'s bit in ``bits`` images."""
        self._load()
        return self._bits[name]

    def bits(self, bgr: np.ndarray) -> np.ndarray:
        """uint8 image of colour bits per pixel; ``mask`` picks one colour out of it (the
        table may hold other detectors' colours too)."""
        bgra = cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA)
        index = np.bitwise_and(bgra.view("<u4")[..., 0], 0xFFFFFF)
        return np.take(self.table, index)

    def mask(self, bits: np.ndarray, name: str) -> np.ndarray:
        """Non-zero where ``bits`` has colour ``name`` (values 0 or the colour's bit)."""
        return cv2.bitwise_and(bits, self.bit(name))


@dataclass(frozen=True)
class Shrunk:
    """A frame brought to processing size; ``scale`` maps processing pixels to full-frame ones."""

    image: np.ndarray
    scale_x: float
    scale_y: float

    def to_full(self, x: float, y: float) -> tuple[float, float]:
        return x * self.scale_x, y * self.scale_y


def processing_size(shape: tuple[int, ...], size: tuple[int, int] | list[int] | None) -> tuple[int, int]:
    """(w, h) to process at: ``size`` if the frame is larger, never an enlargement."""
    h, w = shape[:2]
    if not size:
        return w, h
    scale = min(size[0] / w, size[1] / h, 1.0)
    return max(1, round(w * scale)), max(1, round(h * scale))


def shrink(bgr: np.ndarray, size: tuple[int, int] | list[int] | None, blur: int = 0, sigma: float = 3.0) -> Shrunk:
    """Nearest-neighbour resize (as the seeds do) then an optional Gaussian blur."""
    h, w = bgr.shape[:2]
    pw, ph = processing_size(bgr.shape, size)
    small = bgr if (pw, ph) == (w, h) else cv2.resize(bgr, (pw, ph), interpolation=cv2.INTER_NEAREST)
    if blur and blur > 1:
        small = cv2.GaussianBlur(small, (blur, blur), sigma)
    return Shrunk(small, w / pw, h / ph)


@functools.lru_cache(maxsize=16)
def kernel(size: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_RECT, (size, size))


def clean(mask: np.ndarray, open_size: int = 0, close_size: int = 0) -> np.ndarray:
    """Opening removes specks, closing fills pinholes; 0 or 1 leaves the mask alone."""
    if open_size > 1:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel(open_size))
    if close_size > 1:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel(close_size))
    return mask


def clean_region(mask: np.ndarray, open_size: int = 0, close_size: int = 0, margin: int = 0) -> tuple[np.ndarray, int, int]:
    """``clean`` applied only to the box around the mask's pixels; returns (box, x0, y0).

    The box keeps enough empty margin that every erosion and dilation sees the same
    neighbours as on the whole mask, so the result is identical at a fraction of the cost
    when the colour covers a small part of the frame. ``margin`` adds empty border for
    filters that run on the box afterwards.
    """
    x, y, w, h = cv2.boundingRect(mask)
    if w == 0 or h == 0:
        return mask[:0, :0], 0, 0
    pad = open_size // 2 + 2 * (close_size // 2) + 1 + margin
    x0, y0 = max(0, x - pad), max(0, y - pad)
    box = mask[y0:min(mask.shape[0], y + h + pad), x0:min(mask.shape[1], x + w + pad)]
    return clean(box, open_size, close_size), x0, y0


def check_size(size, where: str) -> tuple[int, int] | None:
    """Validate a ``[w, h]`` processing size parameter (None or [] means full frame)."""
    if size is None or size == [] or size == ():
        return None
    if (not isinstance(size, (list, tuple)) or len(size) != 2
            or not all(isinstance(v, int) and v > 0 for v in size)):
        raise ConfigError(f"{where}size: expected [width, height] in pixels, got {size!r}")
    return int(size[0]), int(size[1])


class ColorMasks:
    """The whole preprocessing of a colour detector: shrink, blur, classify, clean."""

    def __init__(self, ranges, size=None, blur: int = 3, open_size: int = 3, close_size: int = 0):
        self.classifier = ColorClassifier(ranges)
        self.size, self.blur, self.open, self.close = size, blur, open_size, close_size

    @property
    def names(self) -> tuple[str, ...]:
        return self.classifier.names

    def __call__(self, bgr: np.ndarray) -> tuple[Shrunk, dict[str, np.ndarray]]:
        """The frame at processing size and each colour's cleaned mask."""
        small = shrink(bgr, self.size, self.blur)
        bits = self.classifier.bits(small.image)
        return small, {name: clean(self.classifier.mask(bits, name), self.open, self.close) for name in self.names}

    def regions(self, bgr: np.ndarray, margin: int = 0) -> tuple[Shrunk, dict[str, tuple[np.ndarray, int, int]]]:
        """Like calling the masks, but each colour's mask is cut to the box around its pixels
        (see ``clean_region``): (box, x0, y0) per colour, an empty box when absent."""
        small = shrink(bgr, self.size, self.blur)
        bits = self.classifier.bits(small.image)
        return small, {name: clean_region(self.classifier.mask(bits, name), self.open, self.close, margin)
                       for name in self.names}


class ColorBased(Detector):
    """A detector whose colours come from a thresholds file: ``thresholds``, ``colors`` (or
    ``color`` when ``colors_key`` says so) and an optional ``space`` parameter.

    The ranges are resolved once, in ``from_config`` with config locations for its errors,
    and handed to ``setup``, which sets ``classifier``.
    """

    colors_key: ClassVar[str] = "colors"
    classifier: ColorClassifier | None = None

    def __init__(self, params=None, ranges: tuple[ColorRange, ...] | None = None):
        super().__init__(params)
        if ranges is None:
            ranges = self.select(self.params, None, ("detectors", self.name))
        self.setup(ranges)

    @classmethod
    def select(cls, params, locate, path: tuple[str, ...]) -> tuple[ColorRange, ...] | None:
        names = list(params.colors) if cls.colors_key == "colors" else [params.color]
        return thresholds.for_detector(params.thresholds, names, getattr(params, "space", None), locate, path,
                                       cls.colors_key)

    @classmethod
    def from_config(cls, values, locate=None, path: tuple[str, ...] = ()):
        try:
            params = params_from_dict(cls.Params, values, locate=locate, path=path)
        except ConfigError as exc:
            raise ConfigError(exc.problems + cls._colour_problems(values, locate, path)) from None
        return cls(params, cls.select(params, locate, path))

    @classmethod
    def _colour_problems(cls, values, locate, path: tuple[str, ...]) -> list[str]:
        """The thresholds and colour problems too, when other parameters already failed."""
        raw = types.SimpleNamespace(**{**vars(cls.Params()), **values})
        try:
            cls.select(raw, locate, path)
        except ConfigError as exc:
            return exc.problems
        except (TypeError, ValueError, AttributeError):
            pass  # the values are too broken to look colours up; their own problems are listed
        return []

    def setup(self, ranges: tuple[ColorRange, ...] | None) -> None:
        raise NotImplementedError

    def prepare(self) -> None:
        if self.classifier is not None:
            self.classifier.prepare()
