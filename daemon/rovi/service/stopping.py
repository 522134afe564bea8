"""A stop request that a signal handler may make.

Python runs a signal handler in the main thread between two bytecodes, possibly while that
thread holds a lock. ``threading.Event.set`` takes the event's lock, so a handler setting the
event the main loop waits on with a timeout deadlocks when the signal lands while the loop is
inside ``Event.wait`` holding it (CPython gh-126434 is the same trap in multiprocessing): the
process then ignores every further SIGTERM until systemd kills it. Here the request is a plain
attribute and the wake-up one byte down a non-blocking pipe; neither takes a lock.
"""

from __future__ import annotations

import os
import select
import signal
import weakref


class StopRequest:
    """Set once, from any thread or a signal handler; ``wait`` wakes at once when it is."""

    def __init__(self) -> None:
        self.reason: str | None = None
        self._r, self._w = os.pipe2(os.O_NONBLOCK | os.O_CLOEXEC)
        # closed with the object, never earlier: a late set() must not write to a reused fd
        weakref.finalize(self, _close, self._r, self._w)

    def set(self, reason: str = "requested") -> None:
        if self.reason is None:
            self.reason = reason
        try:
            os.write(self._w, b"\0")
        except OSError:  # the pipe is full: a wake-up is already pending
            pass

    def wait(self, timeout: float | None = None) -> bool:
        """True once set; otherwise sleeps up to ``timeout`` seconds (a set() ends the sleep)."""
        if self.reason is None:
            select.select([self._r], [], [], timeout)  # the byte stays: later waits return at once
        return self.reason is not None

    def on_signals(self, *signums: int) -> None:
        """Set this request (reason: the signal's name) on each of ``signums``."""
        for signum in signums:
            signal.signal(signum, self._handler)

    def _handler(self, signum: int, frame) -> None:
        self.set(signal.Signals(signum).name)


def _close(*fds: int) -> None:
    for fd in fds:
        os.close(fd)
