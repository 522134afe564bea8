"""One CPU-heavy phase at a time across the suite's two pytest processes (tools/run-tests.sh).

The world scenarios run beside the rest of the suite; both are paced by the wall clock. A scenario and a
test that itself loads both cores (ten robot daemons at once) would starve each other on a 2-core
machine, so each holds this lock while it runs: an flock on one file in build/, which the kernel drops
if the holder dies.
"""

from __future__ import annotations

import fcntl
from contextlib import contextmanager
from pathlib import Path

LOCK = Path(__file__).resolve().parents[1] / "build" / "cpu-heavy.lock"


@contextmanager
def heavy():
    LOCK.parent.mkdir(parents=True, exist_ok=True)
    with open(LOCK, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
