"""The emulator's firmware core on a fake clock: no pty, no thread, every time chosen by the test."""

from __future__ import annotations

import pytest

from rovi.link import messages as m
from rovi.link.emucore import ERROR_INTERVAL_S, WATCHDOG_S, FirmwareCore
from rovi.link.emuwheels import PidGains, PidState, wheel_pid_step
from rovi.link.framing import FrameDecoder, cobs_encode, crc16, encode_frame

T0 = 1000.0  # any origin: the core never reads a clock of its own


class Host:
    """Frames in, decoded frames out, time advanced by hand."""

    def __init__(self, **kwargs):
        self.now = T0
        self.core = FirmwareCore(T0, **kwargs)
        self.decoder = FrameDecoder(accept="mcu")
        self.seq = 0
        self.frames = self._decode(self.core.boot(T0, m.ResetCause.POWER_ON, counted=False))

    def _decode(self, wires):
        return self.decoder.feed(b"".join(wires))

    def step(self, dt: float = 0.001, data: bytes = b"") -> list:
        self.now += dt
        return self._decode(self.core.step(self.now, data))

    def run(self, seconds: float, dt: float = 0.001) -> list:
        out = []
        for _ in range(round(seconds / dt)):
            out += self.step(dt)
        return out

    def send(self, msg, seq: int | None = None) -> list:
        if seq is None:
            seq, self.seq = self.seq, (self.seq + 1) & 0xFF
        return self.step(0.001, encode_frame(msg, seq))

    def hello(self, **kwargs) -> list:
        args = dict(protocol_version=m.PROTOCOL_VERSION, schema_hash=m.SCHEMA_HASH, link_timeout_ms=250,
                    encoder_period_ms=20, sonar_period_ms=0, status_period_ms=0)
        args.update(kwargs)
        return self.send(m.Hello(**args))


def acks(frames):
    return [f.msg.result for f in frames if isinstance(f.msg, m.Ack)]


def test_boot_identify_and_no_session_before_hello():
    h = Host()
    assert isinstance(h.frames[0].msg, m.Identify) and h.frames[0].msg.shutdown_reason == m.ShutdownReason.BOOT
    assert acks(h.send(m.Ping(nonce=1), seq=5)) == [m.Result.NO_SESSION]
    assert acks(h.send(m.Stop(latch=0), seq=9)) == [m.Result.OK]  # STOP is never refused


def test_sequence_duplicate_out_of_order_and_shutdown_latch():
    h = Host()
    h.hello(encoder_period_ms=0)
    assert acks(h.send(m.SetMotors(mode=m.MotorMode.PWM, values=(100,)))) == [m.Result.OK]
    assert acks(h.send(m.SetMotors(mode=m.MotorMode.PWM, values=(100,)), seq=1)) == [m.Result.DUPLICATE]
    assert acks(h.send(m.SetMotors(mode=m.MotorMode.PWM, values=(100,)), seq=7)) == [m.Result.OUT_OF_ORDER]
    assert acks(h.send(m.SetMotors(mode=m.MotorMode.PWM, values=(300,)))) == [m.Result.RANGE]
    assert h.core.fw.counters["dropped"] == 2
    h.send(m.Stop(latch=1))
    assert acks(h.send(m.Buzzer(freq_hz=1000, on_ms=10, off_ms=10, repeat=1))) == [m.Result.SHUTDOWN]
    assert acks(h.send(m.SetPid(kp_milli=1, ki_milli=1, kd_milli=0, period_ms=20))) == [m.Result.OK]


def test_deadman_stops_at_the_link_timeout_on_the_fake_clock():
    h = Host()
    h.hello(encoder_period_ms=0, link_timeout_ms=100)
    h.send(m.SetMotors(mode=m.MotorMode.PWM, values=(120, 120)))
    h.run(0.098)
    assert h.core.wheels[0].pwm == 120
    h.run(0.003)
    assert h.core.wheels[0].pwm == 0 and h.core.fw.deadman_stopped
    assert h.core.fw.counters["deadman_trips"] == 1


def test_errors_are_rate_limited_per_code():
    h = Host()
    h.hello(encoder_period_ms=0)

    def errors(dt):
        return [f.msg for f in h.step(dt, _unknown_id_frame(0x7F)) if isinstance(f.msg, m.Error)]

    first, again, later = errors(0.001), errors(ERROR_INTERVAL_S / 2), errors(ERROR_INTERVAL_S)
    assert [(e.code, e.detail) for e in first] == [(m.ErrorCode.UNKNOWN_MESSAGE, 0x7F)]
    assert again == [] and len(later) == 1


def _unknown_id_frame(msg_id: int) -> bytes:
    """A frame with an id the spec does not know (the id is rejected before the CRC is checked)."""
    body = bytes([msg_id, 0])
    crc = crc16(body)
    return cobs_encode(body + bytes([crc & 0xFF, crc >> 8])) + b"\x00"


def test_watchdog_reset_after_a_hang():
    h = Host()
    h.hello(encoder_period_ms=0)
    h.core.hang(h.now)
    assert h.step(WATCHDOG_S - 0.01) == []
    frames = h.step(0.02)
    ident = [f.msg for f in frames if isinstance(f.msg, m.Identify)]
    assert ident and ident[0].reset_cause == m.ResetCause.WATCHDOG
    assert ident[0].shutdown_reason == m.ShutdownReason.WATCHDOG and h.core.resets == 1


def test_telemetry_on_its_grid_and_speed_sampled_at_the_pid_period():
    h = Host()
    h.hello(encoder_period_ms=50)
    frames = []
    for _ in range(10):  # inside the deadman
        frames += h.send(m.SetMotors(mode=m.MotorMode.PWM, values=(255,)))
        frames += h.run(0.099)
    enc = [f.msg for f in frames if isinstance(f.msg, m.Encoders)]
    assert 19 <= len(enc) <= 21
    # Full PWM: 1500 ticks/s after a few time constants; sampled over 20 ms, i.e. quanta of 50 ticks/s.
    assert enc[-1].wheels[0].ticks_per_s == pytest.approx(1500, abs=60)
    assert enc[-1].wheels[0].count == pytest.approx(h.core.wheels[0].position, abs=80)  # up to 50 ms old


def test_ticks_mode_settles_with_the_default_gains():
    h = Host()
    h.hello(encoder_period_ms=20)
    speeds = []
    for _ in range(30):  # keep the command fresh inside the deadman, as the host does
        h.send(m.SetMotors(mode=m.MotorMode.TICKS, values=(600, 600)))
        speeds += [f.msg.wheels[0].ticks_per_s for f in h.run(0.1) if isinstance(f.msg, m.Encoders)]
    steady = speeds[50:]
    assert abs(sum(steady) / len(steady) - 600) < 30
    assert h.core.wheels[0].pwm == pytest.approx(102, abs=15)  # 600/1500 of full scale, ± a quantum's kick


def test_pid_law_derivative_on_measurement_and_anti_windup():
    gains = PidGains(kp=0.0, ki=0.0, kd=0.1, period_s=0.02)
    pid = PidState()
    assert wheel_pid_step(pid, gains, 600, 0, 0.02) == 0  # a setpoint step kicks nothing
    out = wheel_pid_step(pid, gains, 600, 50, 0.02)  # the measurement rose by one quantum
    assert out == int(0.1 * -50 / 0.02 * 0.02 / (m.PID_D_FILTER_MS / 1000 + 0.02))  # low-passed, not -250
    wind = PidState()
    for _ in range(1000):
        wheel_pid_step(wind, PidGains(kp=0.0, ki=2.0, kd=0.0), 600, 0, 0.02)
    assert wind.integral == pytest.approx(m.PWM_MAX / 2.0)
    assert wheel_pid_step(PidState(), PidGains(kp=10.0, ki=0.0, kd=0.0), -600, 0, 0.02) == -m.PWM_MAX


def test_reset_encoders_and_reboot_zero_the_count_but_not_the_wheel():
    h = Host()
    h.hello(encoder_period_ms=0)
    h.send(m.SetMotors(mode=m.MotorMode.PWM, values=(200,)))
    h.run(0.2)
    moved = h.core.wheels[0].position
    assert h.core.wheels[0].count > 0
    h.send(m.ResetEncoders(mask=1))
    assert h.core.wheels[0].count <= 2 and h.core.wheels[0].position >= moved
    h.run(0.1)
    h.core.boot(h.now, m.ResetCause.EXTERNAL)
    assert h.core.wheels[0].count == 0 and h.core.wheels[0].pwm == 0


def test_stop_out_of_sequence_is_acked_even_when_telemetry_goes_out_with_it():
    """Only an in-sequence OK may ride on a telemetry frame's cumulative seq (found by the conformance test)."""
    h = Host()
    h.hello(encoder_period_ms=1)  # telemetry in every step
    frames = h.send(m.Stop(latch=0), seq=h.seq + 100)
    assert [(f.msg.cmd_seq, f.msg.result) for f in frames if isinstance(f.msg, m.Ack)] == [(h.seq + 100, m.Result.OK)]
    frames = h.send(m.Stop(latch=0))  # in sequence: covered by the ENCODERS frame's seq instead
    assert not [f for f in frames if isinstance(f.msg, m.Ack)] and frames[-1].seq == h.seq


def test_emulator_state_gives_the_servo_pulse_at_its_own_time_when_the_loop_lags():
    """A loaded machine can stall the emulator's loop while its state is still read: the pulse must
    be the one at the reported t_ms, not the last stepped one (a world scenario once counted a
    servo stalled mid-move at 1338 us as a settled pulse)."""
    from rovi.link.emucore import Servo
    from rovi.link.emulator import Emulator

    now = [100.0]
    emu = Emulator(clock=lambda: now[0])  # not started: no loop steps the core
    emu.core.servos[0] = Servo(1000, 1000, 2000, 100.0, 0.6)
    now[0] += 0.3
    assert emu.state()["servos"][0] == 1500
    now[0] += 1.0
    assert emu.state()["servos"][0] == 2000
    emu.core.servos[1] = Servo(1200, 1200, 1800, now[0], 0.6)
    emu.core._hang_until = now[0] + 5  # a hung loop moves nothing: the servo holds
    now[0] += 0.3
    assert emu.state()["servos"][1] == 1200
