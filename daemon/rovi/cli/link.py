"""``rovi link --port PORT ACTION``: talk to the MCU directly (firmware, emulator or simavr)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import queue
import statistics
import sys
import time


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("link", help="talk to the MCU: info, ping, motors, stop, beep, rgb, servo, watch, demo",
                       description="PORT is a serial device (/dev/ttyACM0, /dev/rovi-mcu), a pyserial URL, "
                       "'emulator' (the built-in emulator on a pty) or 'simavr' (the real firmware in simavr).")
    p.add_argument("--port", required=True, help="device, pyserial URL, emulator or simavr")
    p.add_argument("--baud", type=int, default=None, help="baud rate (default from the protocol spec)")
    p.add_argument("--link-timeout-ms", type=int, default=None, help="deadman timeout asked for in HELLO")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    actions.add_parser("info", help="print IDENTIFY as JSON")
    a = actions.add_parser("ping", help="round-trip times as JSON")
    a.add_argument("-n", type=int, default=20, help="number of pings")
    a = actions.add_parser("motors", help="set motor PWM (-255..255) per channel for a moment")
    a.add_argument("values", type=int, nargs="+")
    a.add_argument("--ticks", action="store_true", help="values are target ticks/s (MCU wheel PID)")
    a.add_argument("--seconds", type=float, default=1.0, help="how long to hold them (then STOP)")
    actions.add_parser("stop", help="send STOP and wait for its ack")
    a = actions.add_parser("beep", help="beep FREQ Hz for MS ms")
    a.add_argument("freq", type=int)
    a.add_argument("ms", type=int)
    a.add_argument("--repeat", type=int, default=1)
    a = actions.add_parser("rgb", help="set RGB pixel I to R G B")
    for name in ("index", "r", "g", "b"):
        a.add_argument(name, type=int)
    a = actions.add_parser("servo", help="move servo ID to US µs over MS ms")
    for name in ("id", "us", "ms"):
        a.add_argument(name, type=int)
    a = actions.add_parser("watch", help="print telemetry as JSON lines")
    a.add_argument("--seconds", type=float, default=None, help="stop after this long (default: until Ctrl-C)")
    actions.add_parser("demo", help="drive a short motor pattern and print the telemetry")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rovi.link import messages as m
    from rovi.link.robot import open_robot

    kwargs = {"baud": args.baud}
    if args.link_timeout_ms:
        kwargs["link_timeout_ms"] = args.link_timeout_ms
    if args.action == "info":
        kwargs.update(encoder_period_ms=0, sonar_period_ms=0, status_period_ms=0)
    robot = open_robot(args.port, **kwargs)
    try:
        return ACTIONS[args.action](robot, args, m)
    except ValueError as exc:  # a value outside the protocol's limits: a usage error
        print(f"rovi link {args.action}: {exc}", file=sys.stderr)
        return 2
    finally:
        robot.close()


def _print(obj) -> None:
    print(json.dumps(obj, sort_keys=True), flush=True)


def _msg(msg) -> dict:
    return {"message": msg.NAME, **json.loads(json.dumps(dataclasses.asdict(msg)))}


def _info(robot, args, m) -> int:
    _print(_msg(robot.identify) | {"port": args.port})
    return 0


def _ping(robot, args, m) -> int:
    rtts = [robot.ping() * 1000 for _ in range(max(1, args.n))]
    rtts.sort()
    _print({"n": len(rtts), "rtt_p50_ms": round(statistics.median(rtts), 3),
            "rtt_p99_ms": round(rtts[min(len(rtts) - 1, int(0.99 * len(rtts)))], 3),
            "rtt_max_ms": round(rtts[-1], 3)})
    return 0


def _ack_result(robot, seq, m) -> int:
    result = robot.wait_acked(seq, 0.5)
    if result is None:
        print("rovi link: no ack", file=sys.stderr)
        return 1
    if result != m.Result.OK:
        print(f"rovi link: {m.RESULT_TEXT.get(result, result)}", file=sys.stderr)
        return 1
    return 0


def _motors(robot, args, m) -> int:
    mode = m.MotorMode.TICKS if args.ticks else m.MotorMode.PWM
    seq = robot.set_motors(args.values, mode)
    status = _ack_result(robot, seq, m)
    _hold(robot, args.values, args.seconds, mode)
    if robot.encoders:
        _print(_msg(robot.encoders.msg))
    return status


def _hold(robot, values, seconds: float, mode: int = 0) -> None:
    """Renew a setpoint for a while: the session only repeats setpoints the caller keeps fresh."""
    deadline = time.monotonic() + max(0.0, seconds)
    while time.monotonic() < deadline:
        robot.set_motors(values, mode)
        time.sleep(min(0.1, max(0.0, deadline - time.monotonic())))


def _stop(robot, args, m) -> int:
    if not robot.stop():
        print("rovi link: STOP was not acked", file=sys.stderr)
        return 1
    return 0


def _beep(robot, args, m) -> int:
    return _ack_result(robot, robot.beep(args.freq, args.ms, repeat=args.repeat), m)


def _rgb(robot, args, m) -> int:
    return _ack_result(robot, robot.rgb([(args.index, args.r, args.g, args.b)]), m)


def _servo(robot, args, m) -> int:
    return _ack_result(robot, robot.servos([(args.id, args.us, args.ms)]), m)


def _watch(robot, args, m) -> int:
    # The link's I/O thread only queues; this thread prints, so a closed pipe ends the command here.
    frames: queue.SimpleQueue = queue.SimpleQueue()
    robot.session.add_frame_hook(lambda frame, t: frames.put((frame.msg, t))
                                 if frame.msg.NAME in ("ENCODERS", "SONAR", "STATUS", "ERROR") else None)
    deadline = None if args.seconds is None else time.monotonic() + args.seconds
    while deadline is None or time.monotonic() < deadline:
        try:
            msg, t = frames.get(timeout=0.05)
        except queue.Empty:
            continue
        _print(_msg(msg) | {"t_s": round(t, 4)})
    return 0


def _demo(robot, args, m) -> int:
    """Forward, spin, reverse, stop; telemetry printed as JSON lines along the way."""
    ident = robot.identify
    _print({"event": "connected", "board": ident.board, "motors": ident.motors, "port": args.port,
            "firmware": f"{ident.fw_major}.{ident.fw_minor}.{ident.fw_patch}"})
    n = ident.motors
    pattern = [("forward", [150] * n), ("spin left", [-120, 120] * (n // 2)), ("reverse", [-150] * n)]
    robot.beep(1900, 200)
    for name, values in pattern:
        _hold(robot, values, 0.6)
        enc, sonar, status = robot.encoders, robot.sonar, robot.status
        _print({"step": name, "pwm": values,
                "counts": [w.count for w in enc.msg.wheels] if enc else None,
                "ticks_per_s": [w.ticks_per_s for w in enc.msg.wheels] if enc else None,
                "sonar_mm": sonar.msg.mm if sonar else None,
                "uptime_ms": status.msg.uptime_ms if status else None})
    acked = robot.stop()
    rtt = robot.ping() * 1000
    s = robot.stats
    _print({"step": "stop", "acked": acked, "rtt_ms": round(rtt, 3), "tx_frames": s.tx_frames,
            "rx_frames": s.rx_frames, "retransmits": s.retransmits, "decoder_errors": s.decoder.errors})
    return 0 if acked else 1


ACTIONS = {"info": _info, "ping": _ping, "motors": _motors, "stop": _stop, "beep": _beep, "rgb": _rgb,
           "servo": _servo, "watch": _watch, "demo": _demo}
