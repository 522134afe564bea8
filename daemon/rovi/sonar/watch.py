"""One staleness rule for the sonar, whichever source it comes from (SONAR telemetry or the host's I2C).

A reading is usable when its status is OK or OUT_OF_RANGE (far: nothing in range) and it is younger than ``stale_s``. Its age counts from the
first time its ``t_ms`` was seen: a source that keeps repeating an old reading (a firmware whose poll
stopped, an I2C read blocked in the kernel) ages it like silence does. Without a usable reading the view
says why (``fault``), and whether a sonar is there to be missed at all (``expected``: the board announced
one in IDENTIFY, or ``sonar.source`` is ``i2c``).
"""

from __future__ import annotations

from dataclasses import dataclass

from rovi.link import messages as m


@dataclass(frozen=True, slots=True)
class SonarView:
    mm: int | None  # a usable reading, else None
    t: float | None  # host time that reading first arrived (tells a new reading from a repeat)
    expected: bool  # the robot has a sonar, so missing readings are a fault
    fault: str = ""  # why there is no usable reading ("" when there is one)


class SonarWatch:
    def __init__(self, stale_s: float = 0.5):
        self.stale_s = stale_s
        self._t_ms: int | None = None
        self._first_t = 0.0

    def view(self, telemetry, expected: bool, now: float) -> SonarView:
        """``telemetry``: the latest SONAR (``.msg`` with t_ms/mm/status, ``.t`` its arrival) or None."""
        if telemetry is None:
            return SonarView(None, None, expected, "no reading yet" if expected else "none on this robot")
        msg = telemetry.msg
        if msg.t_ms != self._t_ms:
            self._t_ms, self._first_t = msg.t_ms, telemetry.t
        # OUT_OF_RANGE is a reading (nothing within SONAR_MAX_MM), not a fault, as on the firmware: a
        # robot in an open hall must not stop because nothing is in front of it.
        far = msg.status == m.SonarStatus.OUT_OF_RANGE
        if msg.status != m.SonarStatus.OK and not far:
            text = m.SONARSTATUS_TEXT.get(int(msg.status), f"status {msg.status}")
            return SonarView(None, None, expected, text if expected else "none on this robot")
        age = now - self._first_t
        if age > self.stale_s:
            return SonarView(None, None, expected, f"no new reading for {age:.1f} s")
        mm = max(int(msg.mm), m.SONAR_MAX_MM + 1) if far else int(msg.mm)
        return SonarView(mm, self._first_t, expected)
