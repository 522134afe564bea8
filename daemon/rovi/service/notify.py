"""sd_notify(3) over ``NOTIFY_SOCKET``: READY=1, STATUS=, WATCHDOG=1, STOPPING=1.

The protocol is one datagram of newline-separated ``KEY=VALUE`` lines to a unix datagram socket;
an address starting with ``@`` is in the abstract namespace (leading NUL byte). Written here
instead of importing systemd.daemon so it also works, and is testable, without libsystemd.
"""

from __future__ import annotations

import os
import socket


class Notifier:
    """Sends notifications when started by systemd (``NOTIFY_SOCKET`` set); does nothing otherwise."""

    def __init__(self, environ: dict[str, str] | None = None):
        env = os.environ if environ is None else environ
        address = env.get("NOTIFY_SOCKET", "")
        self.address: str | bytes | None = None
        if address.startswith("@"):
            self.address = b"\0" + address[1:].encode()
        elif address.startswith("/"):
            self.address = address
        self._sock: socket.socket | None = None
        self.watchdog_s = self._watchdog_interval(env)

    @staticmethod
    def _watchdog_interval(env) -> float | None:
        """WATCHDOG_USEC in seconds, if it is meant for this process (WATCHDOG_PID unset or ours)."""
        usec, pid = env.get("WATCHDOG_USEC"), env.get("WATCHDOG_PID")
        if not usec or (pid and pid != str(os.getpid())):
            return None
        try:
            value = int(usec)
        except ValueError:
            return None
        return value / 1e6 if value > 0 else None

    @property
    def enabled(self) -> bool:
        return self.address is not None

    def notify(self, **fields: object) -> bool:
        """``notify(READY=1, STATUS="...")``; True when the datagram went out."""
        if self.address is None:
            return False
        payload = "\n".join(f"{k}={v}" for k, v in fields.items()).encode()
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.sendto(payload, self.address)
            return True
        except OSError:
            return False  # systemd gone or not listening: never a reason to stop driving safely

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
