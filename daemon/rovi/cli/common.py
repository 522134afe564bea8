"""What every sub-command shares: argument types that refuse NaN and out-of-range numbers, the
``--link PATH`` check, and the closed-pipe exit.

Argument types raise ``argparse.ArgumentTypeError`` so a bad number is one usage line and exit 2.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
from collections.abc import Callable

from rovi.errors import ConfigError

_pipe_closed = threading.Event()


def number(kind: type = float, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False) -> Callable[[str], float]:
    """An argparse type: ``kind`` (int or float) within [lo, hi] ((lo, hi] when ``lo_open``); never NaN."""

    def parse(text: str):
        try:
            # int: decimal (leading zeros too) or 0x/0o/0b
            value = (int(text) if text.strip().lstrip("+-").isdigit() else int(text, 0)) if kind is int \
                else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}")
        if kind is not int and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        below = lo is not None and (value <= lo if lo_open else value < lo)
        if below or (hi is not None and value > hi):
            bound = [f"{'>' if lo_open else '>='} {lo:g}"] if lo is not None else []
            bound += [f"<= {hi:g}"] if hi is not None else []
            raise argparse.ArgumentTypeError(f"{text}: must be {' and '.join(bound)}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its own messages
    return parse


# A duration on the command line: (0, 3600] seconds (rovi ctl, rovi fleet, rovi world).
SECONDS = number(float, 0, 3600, lo_open=True)


def assignment(text: str) -> tuple[str, object]:
    """An argparse type: ``KEY=VALUE`` with a YAML value (``0.3``, ``true``, ``red``; empty: "")."""
    import yaml

    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, yaml.safe_load(value) if value else ""
    except yaml.YAMLError:
        raise argparse.ArgumentTypeError(f"{key}: {value!r} is not a YAML value") from None


def check_link_path(path: str) -> None:
    """Refuse a ``--link`` target that is not absent or a symlink to a pty (a stale one of ours).

    What else is there (a file, a device node, someone's symlink) is never deleted."""
    if os.path.lexists(path) and not (os.path.islink(path) and os.readlink(path).startswith("/dev/pts/")):
        raise ConfigError(f"--link {path}: exists and is not a symlink to a pty; not replacing it")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ConfigError(f"--link {path}: folder {folder} does not exist")


def on_closed_pipe() -> int:
    """stdout's reader went away (``| head -1``): leave quietly, as Unix tools do.

    Later writes and the interpreter's final flush go to /dev/null instead of raising again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass
    return 1


def end_main_on_closed_pipe() -> None:
    """A thread that dies printing to a closed pipe ends the command, instead of leaving the main
    thread waiting for output that will never come. Installed once per process."""
    previous = threading.excepthook
    if getattr(previous, "rovi_closed_pipe", False):
        return

    def hook(args: threading.ExceptHookArgs) -> None:
        if issubclass(args.exc_type, BrokenPipeError):
            _pipe_closed.set()
            import _thread

            _thread.interrupt_main()
            return
        previous(args)

    hook.rovi_closed_pipe = True  # type: ignore[attr-defined]
    threading.excepthook = hook


def pipe_closed() -> bool:
    return _pipe_closed.is_set()
