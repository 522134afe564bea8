"""Decisions onto the link: motor values every tick, servos/beep/RGB only when they change.

Link trouble never raises out of here: the session reconnects by itself and the firmware's
deadman holds the motors at 0 meanwhile; each kind of failure is logged once.
"""

from __future__ import annotations

import logging
import math
import time

from rovi.config.schema import PidConfig, RobotConfig
from rovi.errors import FirmwareShutdown, LinkError
from rovi.link.messages import MotorMode
from rovi.motion.arbiter import Decision

log = logging.getLogger("rovi.actuator")


class Actuator:
    def __init__(self, robot, robot_cfg: RobotConfig, pid: PidConfig, sonar=None):
        self.robot = robot
        self.sonar = sonar or robot  # whoever drives the sonar's pixels: the MCU, or the host's I2C sonar
        self.cfg = robot_cfg
        self.mode = MotorMode.TICKS if pid.motor_mode == "ticks" else MotorMode.PWM
        self.invert = robot_cfg.motor_invert or [False] * len(robot_cfg.motor_map)
        self.last_motors: tuple[int, ...] | None = None
        self.last_sent_t: float | None = None  # monotonic time the last SET_MOTORS bytes were written
        self._steer_us: int | None = None
        self._sonar_light = None  # what the sonar's pixels show, as far as we know
        self._last_proposal = None
        self._failing: str | None = None
        self.closed = False  # after shutdown() nothing but STOP goes out, even from a late pipeline tick

    def wheel_counts(self, encoders) -> tuple[int, ...]:
        """Encoder counts in wheel order (the kinematics'), undoing the channel map and inversion."""
        wheels = encoders.wheels
        return tuple((-1 if inv else 1) * wheels[ch].count if ch < len(wheels) else 0
                     for ch, inv in zip(self.cfg.motor_map, self.invert))

    def wheel_speeds(self, encoders) -> tuple[float, ...]:
        """Measured rim speeds (m/s) in wheel order, from the firmware's ticks/s."""
        wheels = encoders.wheels
        per_tick = 2 * math.pi * self.cfg.wheel_radius_m / self.cfg.ticks_per_rev
        return tuple((-1 if inv else 1) * wheels[ch].ticks_per_s * per_tick if ch < len(wheels) else 0.0
                     for ch, inv in zip(self.cfg.motor_map, self.invert))

    def apply(self, decision: Decision) -> None:
        if self.closed:
            return
        try:
            seq = self.robot.set_motors(decision.motors, mode=self.mode)
            if seq is not None:
                self.last_sent_t = time.monotonic()
                self.last_motors = decision.motors
            if decision.steer_us is not None and decision.steer_us != self._steer_us:
                if self.robot.servos([(self.cfg.steering.servo, decision.steer_us, 0)]) is not None:
                    self._steer_us = decision.steer_us
            p = decision.proposal
            if p is not None and p is not self._last_proposal:
                prev = self._last_proposal
                if p.beep is not None:
                    self.robot.beep(p.beep.freq_hz, p.beep.on_ms, p.beep.off_ms, p.beep.repeat)
                if p.rgb and (prev is None or prev.rgb != p.rgb):
                    self.robot.rgb(p.rgb)
                if p.servos and (prev is None or prev.servos != p.servos):
                    self.robot.servos(p.servos)
                light = p.sonar_rgb
                if light is not None and light != self._sonar_light:
                    if self.sonar.sonar_rgb(light.mode, light.rgb1, light.rgb2, light.cycles) is not None:
                        self._sonar_light = light
            self._last_proposal = p
            self._failing = None
        except (LinkError, FirmwareShutdown, ValueError) as exc:
            kind = type(exc).__name__
            if self._failing != kind:
                self._failing = kind
                log.warning("cannot actuate: %s", exc, extra={"ROVI_EVENT": "actuate_failed"})

    def shutdown(self, timeout: float = 0.2) -> bool:
        """Refuse every later command, then STOP; True when acked."""
        self.closed = True
        return self.stop(timeout)

    def stop(self, timeout: float = 0.2) -> bool:
        """STOP and wait for its ack; True when acked."""
        try:
            acked = self.robot.stop(timeout=timeout)
        except LinkError:
            acked = False
        self.last_motors = (0,) * len(self.last_motors or ())
        return acked
