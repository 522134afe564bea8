"""Per-frame stage latencies and counters, summarised for STATUS=, the stats line and the benchmark."""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass

STAGES = ("wait", "detect", "decide", "send", "total")  # total: capture timestamp -> motor bytes written


def percentile(values: list[float], q: float) -> float:
    if not values:
        return 0.0
    ordered = sorted(values)
    index = min(len(ordered) - 1, max(0, int(round(q / 100 * (len(ordered) - 1)))))
    return ordered[index]


@dataclass(frozen=True, slots=True)
class Summary:
    fps: float
    frames: int
    dropped: int
    p50_ms: float
    p99_ms: float
    stage_p50_ms: dict[str, float]
    overhead_ms: float  # total minus detector time (p50)


class PipelineStats:
    """Thread-safe: the pipeline thread records, the main thread summarises."""

    def __init__(self, window: int = 1000):
        self._lock = threading.Lock()
        self._stages = {name: deque(maxlen=window) for name in STAGES}
        self._overhead = deque(maxlen=window)
        self.frames = 0
        self.ticks = 0  # pipeline iterations, with or without a frame: the watchdog's progress count
        self._mark_t = time.monotonic()
        self._mark_frames = 0

    def record(self, stages: dict[str, float]) -> None:
        with self._lock:
            self.frames += 1
            for name, ms in stages.items():
                self._stages[name].append(ms)
            self._overhead.append(stages.get("total", 0.0) - stages.get("detect", 0.0))

    def tick(self) -> None:
        self.ticks += 1

    def summary(self, dropped: int = 0, reset_rate: bool = True) -> Summary:
        now = time.monotonic()
        with self._lock:
            elapsed = max(now - self._mark_t, 1e-6)
            fps = (self.frames - self._mark_frames) / elapsed
            if reset_rate:
                self._mark_t, self._mark_frames = now, self.frames
            total = list(self._stages["total"])
            stage_p50 = {name: round(percentile(list(v), 50), 3) for name, v in self._stages.items()}
            overhead = percentile(list(self._overhead), 50)
        return Summary(round(fps, 2), self.frames, dropped, round(percentile(total, 50), 3),
                       round(percentile(total, 99), 3), stage_p50, round(overhead, 3))
