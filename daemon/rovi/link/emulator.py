"""A Python implementation of the rovi firmware's behaviour, on a pty (``rovi emulate``).

It speaks the exact protocol (same generated tables, same sequence/ack/deadman/shutdown rules as
firmware/rovi), models motors → first-order wheel speed → encoder counts, a settable sonar, the
buzzer, RGB and servos, and records what it received with timestamps (like gpiozero's mock
pins) so tests can assert on it. Faults can be injected: byte drop/corruption each way, added
delay, a simulated reset, going silent. Where it differs from the firmware, the firmware is
the reference.
"""

from __future__ import annotations

import dataclasses
import json
import os
import random
import select
import threading
import time
import tty
from dataclasses import dataclass, field

from rovi.link import messages as m
from rovi.link.framing import FrameDecoder, encode_frame

LOOP_S = 0.001  # model step; the firmware's loop is faster, 1 ms is enough for the host's timers
MOTOR_TAU_S = 0.08  # first-order time constant of wheel speed
MAX_TICKS_PER_S = 1500.0  # wheel speed at PWM 255
ERROR_INTERVAL_S = 0.1  # the firmware's LINK_ERROR_INTERVAL_MS
WATCHDOG_S = 0.256  # WDTO_250MS: 32768 cycles of the AVR's 128 kHz watchdog oscillator
BOARD = "emulator"
FW_VERSION = (0, 1, 0)


@dataclass
class Faults:
    """Fault injection; rates are per byte, each way."""

    drop_in: float = 0.0
    corrupt_in: float = 0.0
    drop_out: float = 0.0
    corrupt_out: float = 0.0
    delay_ms: float = 0.0
    silent: bool = False


@dataclass(slots=True)
class Received:
    t: float
    seq: int
    msg: object
    result: int | None  # None for HELLO/PING answered otherwise


@dataclass
class Wheel:
    pwm: int = 0
    speed: float = 0.0  # ticks/s
    position: float = 0.0  # ticks the wheel really turned (RESET_ENCODERS does not touch it)
    offset: float = 0.0  # position at the last RESET_ENCODERS: the firmware counts from here
    target_tps: int = 0
    integral: float = 0.0
    last_error: float = 0.0


@dataclass
class Buzzer:
    freq_hz: int = 0
    on_ms: int = 0
    off_ms: int = 0
    remaining: int = 0
    on: bool = False
    phase_end: float = 0.0
    beeps: int = 0


@dataclass
class Servo:
    pulse_us: int = 0
    start_us: int = 0
    target_us: int = 0
    start_t: float = 0.0
    duration_s: float = 0.0


@dataclass
class FirmwareState:
    """Everything the firmware keeps between loop iterations."""

    expected: int = 0
    session: bool = False
    shutdown: int = m.ShutdownReason.BOOT
    link_timeout_s: float = m.LINK_TIMEOUT_MS / 1000
    periods_s: dict = field(default_factory=lambda: {"enc": 0.0, "sonar": 0.0, "status": 0.0})
    next_due: dict = field(default_factory=lambda: {"enc": 0.0, "sonar": 0.0, "status": 0.0})
    last_valid_rx: float = 0.0
    deadman_stopped: bool = False
    mode: int = m.MotorMode.PWM
    pid: tuple = (0.2, 2.0, 0.0, 0.02)  # the firmware's PID_DEFAULT_* until SET_PID
    counters: dict = field(default_factory=lambda: dict(rx_overruns=0, dropped=0, deadman_trips=0))


class Emulator:
    def __init__(self, motors: int = 4, servos: int = 8, rgb: int = 1, sonar: bool = True,
                 faults: Faults | None = None, seed: int | None = None, link_path: str | None = None,
                 schema_hash: int = m.SCHEMA_HASH):
        self.motors, self.servo_count, self.rgb_count = motors, servos, rgb
        self.faults = faults or Faults()
        self.link_path = link_path
        self.schema_hash = schema_hash  # another value plays a firmware built from another spec
        self._rng = random.Random(seed)
        self._lock = threading.RLock()
        self.fw = FirmwareState()
        self.wheels = [Wheel() for _ in range(motors)]
        self.buzzer = Buzzer()
        self.servos = [Servo() for _ in range(servos)]
        self.rgb = [(0, 0, 0)] * rgb
        self.sonar_present = sonar
        self.sonar_stuck = False
        self.sonar_mm = 1000
        self.sonar_rgb: m.SonarRgb | None = None
        self.received: list[Received] = []
        self.motor_log: list[tuple[float, tuple[int, ...]]] = []
        self.sent: list[tuple[float, object]] = []
        self.resets = 0
        self._decoder = FrameDecoder(accept="host")
        self._out_queue: list[tuple[float, bytes]] = []
        self._master = self._slave = -1
        self.pty = ""
        self._thread: threading.Thread | None = None
        self._running = False
        self._t0 = time.monotonic()
        self._reset_cause = m.ResetCause.POWER_ON
        self._last_step = 0.0
        self._hang_until = 0.0
        self._rx_last = 0.0
        self._last_reset = 0.0
        self._motor_changed = [0.0] * motors
        self._sonar_status = m.SonarStatus.OK if sonar else m.SonarStatus.ABSENT
        self._error_sent: dict[int, float] = {}

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> str:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo / line discipline between host and emulator
        self.pty = os.ttyname(self._slave)
        if self.link_path:
            if os.path.lexists(self.link_path):
                os.unlink(self.link_path)
            os.symlink(self.pty, self.link_path)
        self._running = True
        self._boot(m.ResetCause.POWER_ON)
        self._thread = threading.Thread(target=self._loop, name="rovi-emulator", daemon=True)
        self._thread.start()
        return self.pty

    def stop(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        for fd in (self._master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = -1
        if self.link_path and os.path.islink(self.link_path):
            os.unlink(self.link_path)

    def now_ms(self) -> int:
        return int((time.monotonic() - self._t0) * 1000)

    # ------------------------------------------------------------------ outside controls

    def simulate_reset(self, cause: int = m.ResetCause.EXTERNAL) -> None:
        """As if the board rebooted: state lost, boot IDENTIFY sent with this reset cause."""
        with self._lock:
            self._boot(cause)

    def hang(self) -> float:
        """A hung loop: nothing runs until the watchdog resets the board (as the AVR's would).

        Returns the emulator time (ms) of the hang, as the simavr harness's reply does."""
        with self._lock:
            # Outputs freeze where they were, as on a real hang, until the watchdog fires.
            now = time.monotonic()
            self._hang_until = now + WATCHDOG_S
            return self._ms(now)

    def set_sonar(self, mm: int | None = None, present: bool | None = None, stuck: bool | None = None) -> None:
        """Distance; absent = no answer on I2C; stuck = the bus hangs (the firmware times out)."""
        with self._lock:
            if mm is not None:
                self.sonar_mm = int(mm)
            if present is not None:
                self.sonar_present = bool(present)
            if stuck is not None:
                self.sonar_stuck = bool(stuck)

    def perturb(self, wheel: int, ticks: int) -> None:
        with self._lock:
            self.wheels[wheel].position += ticks

    def state(self) -> dict:
        """Physical observables, same keys as the simavr harness's `state` command."""
        with self._lock:
            return {
                "t_ms": self.now_ms(),
                "motors": [w.pwm for w in self.wheels],
                "wheels": [{"count": int(w.position), "ticks_per_s": round(w.speed, 1)} for w in self.wheels],
                "servos": [s.pulse_us for s in self.servos],
                "buzzer": {"freq_hz": self.buzzer.freq_hz if self.buzzer.on else 0, "on": self.buzzer.on,
                           "beeps": self.buzzer.beeps},
                "rgb": [list(c) for c in self.rgb],
                "sonar_mm": self.sonar_mm,
                "sonar_present": self.sonar_present,
                "sonar_stuck": self.sonar_stuck,
                "last_reset_ms": self._ms(self._last_reset),
                "sonar_rgb": self._sonar_rgb_state(),
                "resets": self.resets,
                "rx_last_ms": self._ms(self._rx_last),
                "motors_changed_ms": [self._ms(t) for t in self._motor_changed],
                "shutdown_reason": int(self.fw.shutdown),
                "deadman_trips": self.fw.counters["deadman_trips"],
                "counters": self._counters(),
            }

    def _ms(self, t: float) -> float:
        return round((t - self._t0) * 1000, 3) if t else 0.0

    def _sonar_rgb_state(self) -> dict:
        s = self.sonar_rgb
        if s is None:
            return {"mode": 0, "rgb1": [0, 0, 0], "rgb2": [0, 0, 0], "cycles": [0] * 6}
        return {"mode": s.mode, "rgb1": [s.r1, s.g1, s.b1], "rgb2": [s.r2, s.g2, s.b2],
                "cycles": [s.cycle_r1, s.cycle_g1, s.cycle_b1, s.cycle_r2, s.cycle_g2, s.cycle_b2]}


    # ------------------------------------------------------------------ control protocol

    def control(self, cmd: dict) -> dict:
        """One JSON-lines control command -> one reply (``rovi emulate``'s stdin; the simavr harness speaks the same)."""
        name = cmd["cmd"]
        if name == "state":
            return {"ok": True, **self.state()}
        if name == "sonar":
            self.set_sonar(mm=cmd.get("mm"), present=cmd.get("present"), stuck=cmd.get("stuck"))
        elif name == "perturb":
            self.perturb(int(cmd["wheel"]), int(cmd["ticks"]))
        elif name == "hang":
            return {"ok": True, "t_ms": self.hang()}
        elif name == "reset":
            self.simulate_reset()
        elif name == "silent":
            self.faults.silent = bool(cmd.get("on", True))
        elif name == "faults":
            for key in ("drop_in", "corrupt_in", "drop_out", "corrupt_out", "delay_ms"):
                if key in cmd:
                    setattr(self.faults, key, float(cmd[key]))
        elif name == "log":
            return {"ok": True, "received": [
                {"t": r.t, "seq": r.seq, "name": r.msg.NAME, "result": r.result, "fields": _fields(r.msg)}
                for r in list(self.received)[-int(cmd.get("last", 1000)):]],
                "motors": [{"t": t, "pwm": list(pwm)} for t, pwm in list(self.motor_log)]}
        elif name == "quit":
            return {"ok": True, "quit": True}
        else:
            return {"ok": False, "error": f"unknown command {name!r}"}
        return {"ok": True}

    # ------------------------------------------------------------------ assertion helpers

    def received_of(self, name: str) -> list[Received]:
        with self._lock:
            return [r for r in self.received if r.msg.NAME == name]

    def executed(self, name: str) -> list[Received]:
        return [r for r in self.received_of(name) if r.result == m.Result.OK]

    def wait_for(self, predicate, timeout: float = 2.0, poll: float = 0.005) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if predicate(self):
                    return True
            time.sleep(poll)
        with self._lock:
            return bool(predicate(self))

    def motors_at(self, t: float) -> tuple[int, ...]:
        """PWM outputs in effect at host monotonic time t."""
        with self._lock:
            current = (0,) * self.motors
            for stamp, pwm in self.motor_log:
                if stamp > t:
                    break
                current = pwm
            return current

    # ------------------------------------------------------------------ firmware behaviour

    def _boot(self, cause: int) -> None:
        if self._running and self._thread is not None:  # not the power-on boot
            self.resets += 1
            self._last_reset = time.monotonic()
        self.fw = FirmwareState()
        self._sonar_at_boot = self.sonar_present  # IDENTIFY's capability, probed once at boot
        self._reset_cause = cause
        if cause & m.ResetCause.WATCHDOG:
            self.fw.shutdown = m.ShutdownReason.WATCHDOG
        for w in self.wheels:
            w.pwm, w.target_tps, w.integral = 0, 0, 0.0
        self._log_motors()
        self.buzzer = Buzzer(beeps=self.buzzer.beeps)
        self._decoder = FrameDecoder(accept="host")
        self._send(self._identify())

    def _identify(self) -> m.Identify:
        return m.Identify(
            protocol_version=m.PROTOCOL_VERSION, schema_hash=self.schema_hash, fw_major=FW_VERSION[0],
            fw_minor=FW_VERSION[1], fw_patch=FW_VERSION[2], board=BOARD, motors=self.motors,
            encoders=self.motors, servos=self.servo_count, rgb=self.rgb_count, sonar=int(self.sonar_present),
            rx_buffer=m.RX_BUFFER, reset_cause=self._reset_cause, shutdown_reason=self.fw.shutdown,
        )

    def _loop(self) -> None:
        while self._running:
            try:
                ready, _, _ = select.select([self._master], [], [], LOOP_S)
            except (OSError, ValueError):
                return
            data = b""
            if ready:
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    data = b""  # no host has the pty open yet (EIO): keep running
            now = time.monotonic()
            with self._lock:
                if now < self._hang_until:
                    continue
                if self._hang_until:
                    self._hang_until = 0.0
                    self._boot(m.ResetCause.WATCHDOG)
                self._iteration(self._inject_in(data), now)
            self._flush_out(now)

    def _iteration(self, data: bytes, now: float) -> None:
        st = self._decoder.stats
        unknown, bad_length = st.unknown_id, st.bad_length
        frames = self._decoder.feed(data)
        if data:
            self._rx_last = now
        if st.unknown_id != unknown:
            self._send_error(m.ErrorCode.UNKNOWN_MESSAGE, self._decoder.last_rejected_id, now)
        if st.bad_length != bad_length:
            self._send_error(m.ErrorCode.BAD_LENGTH, self._decoder.last_rejected_id, now)
        acks: list[m.Ack] = []
        for frame in frames:
            self.fw.last_valid_rx = now
            result = self._dispatch(frame, now)
            if result is not None:
                acks.append(m.Ack(cmd_seq=frame.seq, result=result))
        self._check_sonar(now)
        telemetry = self._telemetry(now)
        for ack in acks:
            if ack.result != m.Result.OK or not telemetry:
                self._send(ack)
        for msg in telemetry:
            self._send(msg)
        self._deadman(now)
        self._step_model(now)

    def _dispatch(self, frame, now: float) -> int | None:
        msg, seq, fw = frame.msg, frame.seq, self.fw
        if isinstance(msg, m.Hello):
            self._record(now, seq, msg, None)
            self._hello(msg, seq)
            return None
        if isinstance(msg, m.Stop):
            self._stop(msg.latch)
            if fw.session and seq == fw.expected:
                fw.expected = (fw.expected + 1) & 0xFF
            self._record(now, seq, msg, m.Result.OK)
            return m.Result.OK
        if not fw.session:
            self._record(now, seq, msg, m.Result.NO_SESSION)
            return m.Result.NO_SESSION
        gap = (fw.expected - seq) & 0xFF
        if 0 < gap <= 128:
            self._record(now, seq, msg, m.Result.DUPLICATE)
            return m.Result.DUPLICATE
        if seq != fw.expected:
            self._bump("dropped")
            self._record(now, seq, msg, m.Result.OUT_OF_ORDER)
            return m.Result.OUT_OF_ORDER
        fw.expected = (fw.expected + 1) & 0xFF
        if isinstance(msg, m.Ping):
            self._record(now, seq, msg, None)
            self._send(m.Pong(nonce=msg.nonce, t_us=self._t_us(now)))
            return None
        result = self._execute(msg, now)
        if result != m.Result.OK:
            self._bump("dropped")
        self._record(now, seq, msg, result)
        return result

    def _hello(self, msg: m.Hello, seq: int) -> None:
        fw = self.fw
        fw.expected = (seq + 1) & 0xFF
        fw.session = True
        fw.deadman_stopped = False
        fw.periods_s = {k: 0.0 for k in fw.periods_s}  # a refused HELLO leaves telemetry off
        self._stop(latch=0)  # every HELLO starts from motors at rest, as the firmware does
        if msg.protocol_version != m.PROTOCOL_VERSION or msg.schema_hash != self.schema_hash:
            fw.shutdown = m.ShutdownReason.SCHEMA_MISMATCH
            self._send(self._identify())
            self._send(m.Error(code=m.ErrorCode.SCHEMA_MISMATCH, detail=msg.schema_hash & 0xFFFF))
            return
        if not m.LINK_TIMEOUT_MIN_MS <= msg.link_timeout_ms <= m.LINK_TIMEOUT_MAX_MS:
            fw.shutdown = m.ShutdownReason.BAD_HELLO
            self._send(self._identify())
            return
        fw.shutdown = m.ShutdownReason.NONE
        fw.link_timeout_s = msg.link_timeout_ms / 1000
        fw.periods_s = {"enc": msg.encoder_period_ms / 1000, "sonar": msg.sonar_period_ms / 1000,
                        "status": msg.status_period_ms / 1000}
        now = time.monotonic()
        fw.next_due = {k: now + v for k, v in fw.periods_s.items()}
        self._send(self._identify())

    def _execute(self, msg, now: float) -> int:
        fw = self.fw
        actuating = isinstance(msg, (m.SetMotors, m.Buzzer, m.SetServos, m.SetRgb, m.SonarRgb))
        if actuating and fw.shutdown != m.ShutdownReason.NONE:
            return m.Result.SHUTDOWN
        if isinstance(msg, m.SetMotors):
            if len(msg.values) > self.motors:
                return m.Result.UNSUPPORTED
            if msg.mode == m.MotorMode.PWM and any(abs(v) > m.PWM_MAX for v in msg.values):
                return m.Result.RANGE
            if msg.mode not in (m.MotorMode.PWM, m.MotorMode.TICKS):
                return m.Result.RANGE
            if msg.mode != fw.mode:  # as motors_command: a mode change restarts every wheel's PID
                for w in self.wheels:
                    w.integral, w.last_error = 0.0, 0.0
            fw.mode = msg.mode
            fw.deadman_stopped = False
            for i, w in enumerate(self.wheels):
                value = msg.values[i] if i < len(msg.values) else 0
                if msg.mode == m.MotorMode.PWM:
                    w.pwm, w.target_tps = value, 0
                else:
                    w.target_tps = value
                    if value == 0:  # the firmware zeroes the bridge at once instead of braking by PID
                        w.pwm, w.integral, w.last_error = 0, 0.0, 0.0
            self._log_motors()
        elif isinstance(msg, m.SetPid):
            if not 5 <= msg.period_ms <= 100:
                return m.Result.RANGE
            fw.pid = (msg.kp_milli / 1000, msg.ki_milli / 1000, msg.kd_milli / 1000, msg.period_ms / 1000)
        elif isinstance(msg, m.ResetEncoders):
            for i, w in enumerate(self.wheels):
                if msg.mask & (1 << i):
                    w.offset = w.position
        elif isinstance(msg, m.Buzzer):
            if msg.freq_hz > 20000:
                return m.Result.RANGE
            self.buzzer = Buzzer(msg.freq_hz, msg.on_ms, msg.off_ms, msg.repeat, beeps=self.buzzer.beeps)
            self._buzzer_next(now)
        elif isinstance(msg, m.SetRgb):
            if any(p.index >= self.rgb_count for p in msg.pixels):
                return m.Result.UNSUPPORTED
            for p in msg.pixels:
                self.rgb[p.index] = (p.r, p.g, p.b)
        elif isinstance(msg, m.SetServos):
            if any(s.id >= self.servo_count for s in msg.servos):
                return m.Result.UNSUPPORTED
            if any(not m.SERVO_MIN_US <= s.pulse_us <= m.SERVO_MAX_US for s in msg.servos):
                return m.Result.RANGE
            for s in msg.servos:
                servo = self.servos[s.id]
                start = servo.pulse_us or s.pulse_us
                self.servos[s.id] = Servo(start, start, s.pulse_us, now, s.duration_ms / 1000)
        elif isinstance(msg, m.SonarRgb):
            if msg.mode > 1:
                return m.Result.RANGE
            if not self._sonar_at_boot:
                return m.Result.UNSUPPORTED
            self.sonar_rgb = msg
        return m.Result.OK

    def _stop(self, latch: int) -> None:
        for w in self.wheels:
            w.pwm, w.target_tps, w.integral = 0, 0, 0.0
        self._log_motors()
        self.buzzer.remaining, self.buzzer.on = 0, False
        for s in self.servos:  # servos hold where they are
            s.target_us, s.start_us, s.duration_s = s.pulse_us, s.pulse_us, 0.0
        if latch:
            self.fw.shutdown = m.ShutdownReason.HOST_ESTOP

    def _check_sonar(self, now: float) -> None:
        if not self.sonar_present:
            status = m.SonarStatus.ABSENT
        elif self.sonar_stuck:
            status = m.SonarStatus.TIMEOUT
        else:
            status = m.SonarStatus.OK if 0 <= self.sonar_mm <= m.SONAR_MAX_MM else m.SonarStatus.OUT_OF_RANGE
        if status != self._sonar_status:
            # ABSENT/TIMEOUT are faults of the bus; OUT_OF_RANGE is a reading, not a fault.
            if status in (m.SonarStatus.ABSENT, m.SonarStatus.TIMEOUT):
                self._send_error(m.ErrorCode.SONAR_FAULT, 1, now)
            self._sonar_status = status

    def _deadman(self, now: float) -> None:
        fw = self.fw
        if fw.session and not fw.deadman_stopped and now - fw.last_valid_rx > fw.link_timeout_s:
            if any(w.pwm or w.target_tps for w in self.wheels):
                for w in self.wheels:
                    w.pwm, w.target_tps, w.integral = 0, 0, 0.0
                self._log_motors()
                self._bump("deadman_trips")
            fw.deadman_stopped = True

    def _telemetry(self, now: float) -> list:
        fw, out = self.fw, []
        if not fw.session or fw.shutdown == m.ShutdownReason.SCHEMA_MISMATCH:
            return out
        for key in ("enc", "sonar", "status"):
            period = fw.periods_s[key]
            if period and now >= fw.next_due[key]:
                # The firmware's rule: keep the grid, but after a stall skip ahead instead of bursting.
                fw.next_due[key] += period
                if now >= fw.next_due[key]:
                    fw.next_due[key] = now + period
                out.append(self._telemetry_msg(key, now))
        return out

    def _telemetry_msg(self, key: str, now: float):
        if key == "enc":
            return m.Encoders(t_us=self._t_us(now), wheels=tuple(
                m.EncodersWheel(int(w.position - w.offset), int(max(-32768, min(32767, w.speed))))
                for w in self.wheels))
        if key == "sonar":
            mm = self.sonar_mm if self._sonar_status in (m.SonarStatus.OK, m.SonarStatus.OUT_OF_RANGE) else 0
            return m.Sonar(t_ms=self.now_ms(), mm=max(0, min(0xFFFF, mm)), status=self._sonar_status)
        fw = self.fw
        flags = (1 if fw.deadman_stopped else 0) | (2 if any(w.pwm or w.target_tps for w in self.wheels) else 0)
        flags |= 4 if self._sonar_status == m.SonarStatus.OK else 0
        return m.Status(uptime_ms=self.now_ms(), shutdown_reason=fw.shutdown, flags=flags,
                        loop_max_us=int(LOOP_S * 1e6), **self._counters())

    def _step_model(self, now: float) -> None:
        dt = now - self._last_step if self._last_step else 0.0
        self._last_step = now
        kp, ki, kd, _period = self.fw.pid
        changed = False
        for w in self.wheels:
            if self.fw.mode == m.MotorMode.TICKS and (w.target_tps or w.integral):
                error = w.target_tps - w.speed
                w.integral = max(-255.0, min(255.0, w.integral + ki * error * dt))
                pwm = int(max(-255, min(255, kp * error + w.integral + kd * (error - w.last_error))))
                w.last_error = error
                if pwm != w.pwm:
                    w.pwm, changed = pwm, True
            target = w.pwm / m.PWM_MAX * MAX_TICKS_PER_S
            w.speed += (target - w.speed) * min(1.0, dt / MOTOR_TAU_S)
            w.position += w.speed * dt
        if changed:
            self._log_motors()
        for s in self.servos:
            if s.target_us and s.pulse_us != s.target_us:
                frac = 1.0 if s.duration_s <= 0 else min(1.0, (now - s.start_t) / s.duration_s)
                s.pulse_us = int(round(s.start_us + (s.target_us - s.start_us) * frac))
        b = self.buzzer
        if b.remaining and now >= b.phase_end:
            self._buzzer_next(now)

    def _buzzer_next(self, now: float) -> None:
        b = self.buzzer
        if not b.on and b.remaining > 0 and b.freq_hz:
            b.on, b.phase_end = True, now + b.on_ms / 1000
            b.beeps += 1
        elif b.on:
            b.on = False
            b.remaining -= 1
            b.phase_end = now + b.off_ms / 1000
        else:
            b.remaining = 0

    # ------------------------------------------------------------------ bytes out

    def _send(self, msg) -> None:
        self.sent.append((time.monotonic(), msg))
        if len(self.sent) > 10000:
            del self.sent[:5000]
        wire = encode_frame(msg, self.fw.expected)
        due = time.monotonic() + self.faults.delay_ms / 1000
        self._out_queue.append((due, wire))

    def _flush_out(self, now: float) -> None:
        with self._lock:
            ready = [w for due, w in self._out_queue if due <= now]
            self._out_queue = [(due, w) for due, w in self._out_queue if due > now]
        if not ready or self.faults.silent:
            return
        data = self._inject_out(b"".join(ready))
        try:
            os.write(self._master, data)
        except OSError:
            pass  # host side not open: the bytes are lost, as on a real unplugged line

    def _inject_in(self, data: bytes) -> bytes:
        return _mangle(data, self.faults.drop_in, self.faults.corrupt_in, self._rng)

    def _inject_out(self, data: bytes) -> bytes:
        return _mangle(data, self.faults.drop_out, self.faults.corrupt_out, self._rng)

    # ------------------------------------------------------------------ bookkeeping

    def _record(self, now: float, seq: int, msg, result: int | None) -> None:
        self.received.append(Received(now, seq, msg, result))
        if len(self.received) > 20000:
            del self.received[:10000]

    def _log_motors(self) -> None:
        pwm = tuple(w.pwm for w in self.wheels)
        if not self.motor_log or self.motor_log[-1][1] != pwm:
            now = time.monotonic()
            previous = self.motor_log[-1][1] if self.motor_log else (0,) * len(pwm)
            for i, (a, b) in enumerate(zip(previous, pwm)):
                if a != b:
                    self._motor_changed[i] = now
            self.motor_log.append((now, pwm))
            if len(self.motor_log) > 20000:
                del self.motor_log[:10000]

    def _send_error(self, code: int, detail: int, now: float) -> None:
        """ERROR, at most one per code per ERROR_INTERVAL_S (as the firmware rate-limits them)."""
        if not self.fw.session or now - self._error_sent.get(code, -1.0) < ERROR_INTERVAL_S:
            return
        self._error_sent[code] = now
        self._send(m.Error(code=code, detail=detail & 0xFFFF))

    def _counters(self) -> dict:
        """STATUS counters: the frame errors come from the decoder, made anew at each boot."""
        st = self._decoder.stats
        return {"bad_crc": min(0xFFFF, st.bad_crc), "bad_frame": min(0xFFFF, st.errors - st.bad_crc),
                **self.fw.counters}

    def _bump(self, counter: str) -> None:
        self.fw.counters[counter] = min(0xFFFF, self.fw.counters[counter] + 1)

    def _t_us(self, now: float) -> int:
        return int((now - self._t0) * 1e6) & 0xFFFFFFFF


def _mangle(data: bytes, drop: float, corrupt: float, rng: random.Random) -> bytes:
    if not data or (drop <= 0 and corrupt <= 0):
        return data
    out = bytearray()
    for byte in data:
        if drop and rng.random() < drop:
            continue
        if corrupt and rng.random() < corrupt:
            byte ^= 1 << rng.randrange(8)
        out.append(byte)
    return bytes(out)


def _fields(msg) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(msg)))
