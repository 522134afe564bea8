"""Run a frame's detectors on a pool of threads and merge their detections.

OpenCV releases the GIL inside its calls, so detectors on threads overlap on several cores
without the copying a process pool would need. With one detector (or one worker) it runs
inline: a thread hand-off would only add latency.
"""

from __future__ import annotations

import logging
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from rovi.vision.base import Detection, Detector

log = logging.getLogger("rovi.vision")


@dataclass(slots=True)
class PoolResult:
    detections: list[Detection]
    detect_ms: dict[str, float]  # wall time per detector
    errors: dict[str, str] = field(default_factory=dict)


class DetectorPool:
    def __init__(self, detectors: list[Detector], workers: int | None = None):
        self.detectors = list(detectors)
        self.workers = max(1, workers or os.cpu_count() or 1)
        inline = len(self.detectors) <= 1 or self.workers == 1
        self._executor = None if inline else ThreadPoolExecutor(self.workers, thread_name_prefix="detector")
        self.failures: dict[str, int] = {}
        self.last: PoolResult = PoolResult([], {})

    @property
    def inline(self) -> bool:
        return self._executor is None

    def critical_ms(self, result: PoolResult) -> float:
        """Detector time on the frame's critical path: the sum inline, the slowest one on threads."""
        times = result.detect_ms.values()
        return (sum(times) if self.inline else max(times, default=0.0))

    def _one(self, detector: Detector, image: np.ndarray) -> tuple[list[Detection], float, str | None]:
        start = time.perf_counter()
        try:
            found = list(detector.detect(image))
            error = None
        except Exception as exc:  # one broken detector must not stop the others or the robot's safety stop
            found, error = [], f"{type(exc).__name__}: {exc}"
        return found, (time.perf_counter() - start) * 1000.0, error

    def run(self, image: np.ndarray) -> PoolResult:
        if self._executor is None:
            outcomes = [self._one(d, image) for d in self.detectors]
        else:
            futures = [self._executor.submit(self._one, d, image) for d in self.detectors]
            outcomes = [f.result() for f in futures]
        result = PoolResult([], {})
        self.last = result
        for detector, (found, ms, error) in zip(self.detectors, outcomes):
            result.detections.extend(found)
            result.detect_ms[detector.name] = ms
            if error is not None:
                result.errors[detector.name] = error
                count = self.failures.get(detector.name, 0) + 1
                self.failures[detector.name] = count
                if count == 1:  # log the first failure, count the rest (never a line per frame)
                    log.error("detector %s failed: %s", detector.name, error, extra={"ROVI_EVENT": "detector_error"})
        return result

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
