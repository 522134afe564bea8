"""A small PID controller with a clamped integral (anti-windup) and derivative on the error."""

from __future__ import annotations

from rovi.config.schema import PidGains


class Pid:
    def __init__(self, gains: PidGains):
        self.gains = gains
        self.reset()

    def reset(self) -> None:
        self._integral = 0.0
        self._last_error: float | None = None

    def update(self, error: float, dt: float) -> float:
        g = self.gains
        dt = max(dt, 1e-4)
        self._integral = max(-g.i_limit, min(g.i_limit, self._integral + error * dt))
        derivative = 0.0 if self._last_error is None else (error - self._last_error) / dt
        self._last_error = error
        return g.kp * error + g.ki * self._integral + g.kd * derivative
