"""The one PID controller every host loop uses (heading to a blob, heading to a waypoint, servos...).

Per update, in this order: the deadband (a small error counts as zero and the output rests at 0, so
a motor does not hum around its target), P + I + D, the static-friction offset (added in the
output's direction so a motor with a deadband of its own still moves), the output limit, then the
rate limit (the output moves at most ``rate_limit`` per second, from 0 after a reset). Anti-windup is
by clamping: the integral does not grow while the output is held by a limit in the error's direction,
and it is bounded by ``i_limit`` always. The derivative acts on the measurement when one is given
(no kick when the setpoint steps), else on the error; either through a first-order low-pass.
"""

from __future__ import annotations

import math

from rovi.config.schema import PidGains


def _clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


class Pid:
    def __init__(self, gains: PidGains):
        self.gains = gains
        self.reset()

    def reset(self) -> None:
        self._integral = 0.0
        self._last_error: float | None = None
        self._last_measurement: float | None = None
        self._derivative = 0.0
        self.output = 0.0

    @property
    def integral(self) -> float:
        return self._integral

    def update(self, error: float, dt: float, measurement: float | None = None) -> float:
        """The output for ``error`` (setpoint - measurement) after ``dt`` seconds.

        Pass ``measurement`` to take the derivative on it instead of on the error.
        """
        g = self.gains
        dt = max(dt, 1e-4)
        self._differentiate(error, dt, measurement)
        if abs(error) < g.deadband:
            return self._limit(0.0, dt)
        integral = _clamp(self._integral + error * dt, g.i_limit)
        raw = self._raw(error, integral)
        out = self._limit(raw, dt, commit=False)
        if out != raw and (raw - out) * error > 0:  # held by a limit and integrating into it: freeze
            integral = self._integral
            raw = self._raw(error, integral)
            out = self._limit(raw, dt, commit=False)
        self._integral = integral
        self.output = out
        return out

    def _differentiate(self, error: float, dt: float, measurement: float | None) -> None:
        if measurement is not None:
            last, self._last_measurement = self._last_measurement, measurement
            raw = 0.0 if last is None else -(measurement - last) / dt
        else:
            last, self._last_error = self._last_error, error
            raw = 0.0 if last is None else (error - last) / dt
        alpha = dt / (self.gains.d_filter_s + dt)
        self._derivative += alpha * (raw - self._derivative)

    def _raw(self, error: float, integral: float) -> float:
        g = self.gains
        u = g.kp * error + g.ki * integral + g.kd * self._derivative
        if g.friction and u:
            u += math.copysign(g.friction, u)
        return u

    def _limit(self, u: float, dt: float, commit: bool = True) -> float:
        g = self.gains
        if g.out_limit:
            u = _clamp(u, g.out_limit)
        if g.rate_limit:
            step = g.rate_limit * dt
            u = max(self.output - step, min(self.output + step, u))
        if commit:
            self.output = u
        return u
