"""Camera sources behind one small interface, chosen by ``camera.source`` in the config.

A source opens, returns one BGR frame per ``read()`` (blocking until the next frame is due) and
closes; any failure is a CaptureError, which the capture thread turns into "camera lost" and a
reopen with backoff.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from rovi.config.schema import CameraConfig


@dataclass(frozen=True, slots=True)
class Frame:
    image: np.ndarray
    t: float  # host monotonic time the frame was captured
    seq: int


class FrameSource:
    def __init__(self, cfg: CameraConfig):
        self.cfg = cfg

    def describe(self) -> str:
        return self.cfg.source

    def open(self) -> None:
        raise NotImplementedError

    def read(self) -> np.ndarray:
        raise NotImplementedError

    def close(self) -> None:
        pass


class Pacer:
    """Deadline pacing at ``fps`` for sources that would otherwise deliver frames as fast as they can."""

    def __init__(self, fps: float, enabled: bool = True):
        self.period = 1.0 / fps
        self.enabled = enabled
        self._next: float | None = None

    def wait(self) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if self._next is None or now - self._next > self.period:  # late by a frame: do not burst to catch up
            self._next = now
        else:
            time.sleep(max(0.0, self._next - now))
        self._next += self.period


def open_source(cfg: CameraConfig) -> FrameSource:
    """The source the config names (not yet opened: the capture thread opens it and retries)."""
    if cfg.source == "v4l2":
        from rovi.capture.v4l2 import V4l2Source
        return V4l2Source(cfg)
    if cfg.source == "video":
        from rovi.capture.files import VideoFileSource
        return VideoFileSource(cfg)
    if cfg.source == "images":
        from rovi.capture.files import ImageDirSource
        return ImageDirSource(cfg)
    if cfg.source == "world":
        raise ValueError("camera.source world is built from the whole config: use source_for(config)")
    from rovi.capture.synthetic import SyntheticSource
    return SyntheticSource(cfg)


def source_for(config) -> FrameSource:
    """The source of a whole daemon config: the world needs its world:, robot: and camera: sections."""
    if config.camera.source == "world":
        from rovi.capture.world import WorldSource
        return WorldSource(config)
    return open_source(config.camera)
