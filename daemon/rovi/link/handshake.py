"""When the host says HELLO: the handshake's schedule. No I/O, no clock (``now`` is an argument).

Opening a real serial port raises DTR, which resets an Arduino Mega into its stk500v2
bootloader. The bootloader waits about a second for a byte; any byte puts it in programming
mode, where it stays while bytes keep coming and leaves only after seconds of silence
(firmware/README.md has the figures measured with the real bootloader in simavr). A host that
says HELLO at once and every 250 ms would keep the board from ever starting the sketch.

So after opening a port that resets the board (``wait_for_boot``) the host is silent until the
sketch announces itself (its boot IDENTIFY, or any valid frame: the bootloader sends none
unasked) or a quiet period passes (the port did not reset the board: a reopen with HUPCL
cleared). If a few HELLOs then go unanswered the host falls silent again, long enough for a
bootloader it may have woken to time out and start the sketch (each silence twice the last, up
to BACKOFF_MAX_S, for slower bootloaders). Without ``wait_for_boot``
(a pty, the emulator, a socket) HELLO goes out at once and every HELLO_RETRY_MS, as before.
"""

from __future__ import annotations

from dataclasses import dataclass

from rovi.link import messages as m

# The stock Mega bootloader waits 0.83 s (simulated) for a byte after a reset; the sketch then
# needs a few ms to say IDENTIFY. Old bootloaders wait up to ~2 s.
BOOT_QUIET_S = 2.5
# Unanswered HELLOs (wait mode) before falling silent again.
HELLO_BURST = 3
# The stock bootloader leaves programming mode 4.7 s (simulated) after the last byte it got.
BOOTLOADER_EXIT_S = 6.0
# Each further silence doubles, up to this: bootloaders built without the LED option wait ~7 s,
# and a slow simulator stretches the board's time.
BACKOFF_MAX_S = 30.0

SILENT, HELLO = "silent", "hello"
NOTHING, SEND, TIMEOUT = "nothing", "send", "timeout"


@dataclass(frozen=True)
class HelloTiming:
    quiet_s: float = BOOT_QUIET_S
    retry_s: float = m.HELLO_RETRY_MS / 1000
    burst: int = HELLO_BURST
    backoff_s: float = BOOTLOADER_EXIT_S
    backoff_max_s: float = BACKOFF_MAX_S


class Handshake:
    def __init__(self, wait_for_boot: bool, timing: HelloTiming = HelloTiming()):
        self.wait_for_boot = wait_for_boot
        self.timing = timing
        self.active = False
        self.phase = HELLO
        self.deadline: float | None = None
        self.hellos = 0  # sent in this handshake
        self.silences = 0  # quiet periods entered in this handshake (after the first)
        self._quiet_until = 0.0
        self._last_sent = float("-inf")
        self._burst = 0

    def begin(self, now: float, deadline: float | None, after_open: bool = False, rebooting: bool = False) -> bool:
        """Start a handshake; True when HELLO should go out now.

        ``after_open``: the port was just (re)opened, which resets a board behind a real tty.
        ``rebooting``: the MCU stopped answering while the host was sending, as when it resets
        into its bootloader: our frames may have put it in programming mode, so wait it out.
        """
        self.active = True
        self.deadline = deadline
        self.hellos = self.silences = 0
        if self.wait_for_boot and (after_open or rebooting):
            self.phase = SILENT
            self._quiet_until = now + (self.timing.backoff_s if rebooting else self.timing.quiet_s)
            return False
        return self._send(now)

    def heard(self, now: float) -> bool:
        """A valid MCU frame (a boot IDENTIFY, or anything while silent): the sketch is running and
        listening, so HELLO now. True when HELLO should go out."""
        if not self.active:
            return False
        return self._send(now)

    def poll(self, now: float) -> str:
        """SEND (a HELLO now), TIMEOUT (the deadline passed; the handshake ends) or NOTHING."""
        if not self.active:
            return NOTHING
        if self.deadline is not None and now > self.deadline:
            self.done()
            return TIMEOUT
        if self.phase == SILENT:
            return SEND if now >= self._quiet_until and self._send(now) else NOTHING
        if now - self._last_sent < self.timing.retry_s:
            return NOTHING
        if self.wait_for_boot and self._burst >= self.timing.burst:
            # Maybe a bootloader took our HELLOs for programming: let it time out.
            self.phase = SILENT
            self.silences += 1
            silence = min(self.timing.backoff_s * 2 ** (self.silences - 1), self.timing.backoff_max_s)
            self._quiet_until = now + silence
            return NOTHING
        self._send(now)
        return SEND

    def done(self) -> None:
        self.active = False
        self.deadline = None

    def _send(self, now: float) -> bool:
        if self.phase == SILENT:
            self._burst = 0
        self.phase = HELLO
        self._last_sent = now
        self._burst += 1
        self.hellos += 1
        return True
