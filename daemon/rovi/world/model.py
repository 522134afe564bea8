"""The world file: what the simulated floor holds, as typed dataclasses (read it like a manual).

Coordinates: metres on the floor, x and y as in REP 103 (x forward from the start, y left), z
up; angles in degrees in the file (``yaw_deg`` counter-clockwise from +x). Colours are names
from ``rovi.vision.scene.PALETTE`` or ``"#rrggbb"``. Every object may carry a ``name`` that
events refer to, and ``hidden: true`` to start out of the world until an event shows it.

Loaded with the daemon config's machinery, so a bad file fails with ``file:line: key: what``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from rovi.config.fields import Context, opt
from rovi.config.loader import KeyPath
from rovi.vision.scene import PALETTE

BGR = tuple[int, int, int]
_HEX = re.compile(r"#[0-9a-fA-F]{6}")


def color_bgr(name: str) -> BGR:
    """BGR of a palette name or ``#rrggbb`` (validated at load, so this cannot fail later)."""
    if name.startswith("#"):
        r, g, b = (int(name[i:i + 2], 16) for i in (1, 3, 5))
        return (b, g, r)
    return PALETTE[name]


def check_color(ctx: Context, path: KeyPath, value: str) -> None:
    if value not in PALETTE and not _HEX.fullmatch(value):
        ctx.problem(path, f"unknown colour {value!r} (a name: {', '.join(PALETTE)}; or '#rrggbb')")


def _check_point(ctx: Context, path: KeyPath, value: list[float], n: int = 2) -> None:
    if len(value) != n:
        ctx.problem(path, f"needs {n} numbers, got {len(value)}")


@dataclass
class Floor:
    size: list[float] = opt(factory=lambda: [4.0, 4.0], lo=0.1, hi=100.0, doc="[x, y] metres")
    origin: list[float] = opt(factory=lambda: [-2.0, -2.0], lo=-100.0, hi=100.0,
                              doc="world [x, y] of the floor's corner with the smallest x and y")
    color: str = opt("grey")
    texture: float = opt(0.0, lo=0.0, hi=64.0, doc="std-dev of grey-level speckle in the floor's texture")
    gradient: float = opt(0.0, lo=-0.9, hi=0.9, doc="brightness change from the -x edge to the +x edge (fraction)")
    mm_per_px: float = opt(5.0, lo=0.5, hi=50.0, doc="resolution of the floor's top-down texture")
    outside: str = opt("white", doc="colour of everything beyond the floor (background walls, sky)")

    def validate(self, ctx: Context, path: KeyPath) -> None:
        _check_point(ctx, path + ("size",), self.size)
        _check_point(ctx, path + ("origin",), self.origin)
        check_color(ctx, path + ("color",), self.color)
        check_color(ctx, path + ("outside",), self.outside)
        if len(self.size) == 2 and self.size[0] * self.size[1] / (self.mm_per_px / 1000) ** 2 > 40e6:
            ctx.problem(path + ("mm_per_px",), "floor texture over 40 Mpx: raise mm_per_px")


@dataclass
class Arc:
    center: list[float] = opt(factory=lambda: [0.0, 0.0], lo=-100.0, hi=100.0)
    radius: float = opt(0.5, lo=0.01, hi=100.0)
    start_deg: float = opt(0.0, lo=-3600.0, hi=3600.0)
    end_deg: float = opt(360.0, lo=-3600.0, hi=3600.0)

    def validate(self, ctx: Context, path: KeyPath) -> None:
        _check_point(ctx, path + ("center",), self.center)


@dataclass
class Tape:
    """Line tape on the floor: a polyline through ``points``, or an ``arc``."""

    points: list[list[float]] = opt(factory=list, lo=-100.0, hi=100.0)
    arc: Arc | None = None
    closed: bool = opt(False, doc="polyline: join the last point to the first")
    width: float = opt(0.02, lo=0.002, hi=1.0, doc="metres")
    color: str = opt("black")
    name: str | None = None
    hidden: bool = False

    def validate(self, ctx: Context, path: KeyPath) -> None:
        check_color(ctx, path + ("color",), self.color)
        if (self.arc is None) == (not self.points):
            ctx.problem(path, "needs exactly one of 'points' (two or more) and 'arc'")
        if self.points:
            if len(self.points) < 2:
                ctx.problem(path + ("points",), "needs two or more points")
            for i, p in enumerate(self.points):
                _check_point(ctx, path + ("points", i), p)

    def polyline(self, step_m: float = 0.01) -> list[tuple[float, float]]:
        """The tape's centre line as points (an arc sampled every ``step_m``)."""
        if self.arc is None:
            pts = [(p[0], p[1]) for p in self.points]
            return pts + [pts[0]] if self.closed else pts
        a = self.arc
        span = math.radians(a.end_deg - a.start_deg)
        n = max(2, int(abs(span) * a.radius / step_m) + 1)
        return [(a.center[0] + a.radius * math.cos(math.radians(a.start_deg) + span * i / (n - 1)),
                 a.center[1] + a.radius * math.sin(math.radians(a.start_deg) + span * i / (n - 1))) for i in range(n)]


@dataclass
class Ball:
    """A ball resting on the floor. ``path``: [t, x, y] waypoints (seconds after it starts moving)."""

    color: str = opt("red")
    radius: float = opt(0.03, lo=0.005, hi=1.0, doc="metres")
    position: list[float] = opt(factory=lambda: [1.0, 0.0], lo=-100.0, hi=100.0)
    path: list[list[float]] = opt(factory=list, lo=-100.0, hi=3600.0,
                                  doc="[t, x, y] waypoints, linear between them; t from when it starts")
    moving: bool = opt(True, doc="follows its path from t=0; false: waits for a 'start' event")
    loop: bool = opt(False, doc="after the last waypoint, run the path again")
    name: str | None = None
    hidden: bool = False

    def validate(self, ctx: Context, path: KeyPath) -> None:
        check_color(ctx, path + ("color",), self.color)
        _check_point(ctx, path + ("position",), self.position)
        last = -1.0
        for i, w in enumerate(self.path):
            _check_point(ctx, path + ("path", i), w, 3)
            if len(w) == 3:
                if w[0] < last:
                    ctx.problem(path + ("path", i), "waypoint times must not go back")
                last = w[0]


@dataclass
class Card:
    """A printed card: a QR code, an AprilTag (36h11 by default) or a solid colour.

    Lying on the floor (``upright: false``) its centre is at ``position``; standing, its bottom
    edge is ``elevation`` above the floor and its printed face looks along ``yaw_deg``.
    ``size`` is the edge of the printed symbol; the card adds a white margin around it.
    """

    kind: Literal["qr", "apriltag", "color"] = "qr"
    payload: str = opt("", doc="QR text")
    id: int = opt(0, lo=0, hi=586, doc="AprilTag id")
    family: Literal["tag36h11", "tag36h10", "tag25h9", "tag16h5"] = "tag36h11"
    color: str = opt("red", doc="kind color: the card's colour")
    size: float = opt(0.1, lo=0.01, hi=5.0, doc="metres")
    margin: float = opt(0.15, lo=0.0, hi=1.0, doc="white border each side, as a fraction of size")
    position: list[float] = opt(factory=lambda: [1.0, 0.0], lo=-100.0, hi=100.0)
    yaw_deg: float = opt(180.0, lo=-360.0, hi=360.0, doc="direction the face looks (upright) or its rotation (flat)")
    upright: bool = True
    elevation: float = opt(0.05, lo=0.0, hi=10.0, doc="upright: bottom edge above the floor, metres")
    name: str | None = None
    hidden: bool = False

    def validate(self, ctx: Context, path: KeyPath) -> None:
        _check_point(ctx, path + ("position",), self.position)
        check_color(ctx, path + ("color",), self.color)
        if self.kind == "qr" and not self.payload:
            ctx.problem(path + ("payload",), "a qr card needs a payload")
        if self.kind == "qr" and len(self.payload.encode("utf-8")) > 2900:
            ctx.problem(path + ("payload",), "too long for one QR code (2900 bytes at most)")


@dataclass
class Wall:
    """A vertical wall along a segment (also a sonar target and an obstacle)."""

    start: list[float] = opt(factory=lambda: [2.0, -1.0], lo=-100.0, hi=100.0)
    end: list[float] = opt(factory=lambda: [2.0, 1.0], lo=-100.0, hi=100.0)
    height: float = opt(0.3, lo=0.01, hi=10.0)
    color: str = opt("white")
    name: str | None = None
    hidden: bool = False

    def validate(self, ctx: Context, path: KeyPath) -> None:
        _check_point(ctx, path + ("start",), self.start)
        _check_point(ctx, path + ("end",), self.end)
        check_color(ctx, path + ("color",), self.color)
        if self.start == self.end:
            ctx.problem(path + ("end",), "a wall needs two different end points")


@dataclass
class Box:
    position: list[float] = opt(factory=lambda: [1.0, 0.0], lo=-100.0, hi=100.0, doc="centre [x, y]")
    size: list[float] = opt(factory=lambda: [0.2, 0.2], lo=0.01, hi=100.0, doc="[along x, along y] before yaw")
    yaw_deg: float = opt(0.0, lo=-360.0, hi=360.0)
    height: float = opt(0.2, lo=0.01, hi=10.0)
    color: str = opt("yellow")
    name: str | None = None
    hidden: bool = False

    def validate(self, ctx: Context, path: KeyPath) -> None:
        _check_point(ctx, path + ("position",), self.position)
        _check_point(ctx, path + ("size",), self.size)
        check_color(ctx, path + ("color",), self.color)

    def corners(self) -> list[tuple[float, float]]:
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        hx, hy = self.size[0] / 2, self.size[1] / 2
        return [(self.position[0] + c * dx - s * dy, self.position[1] + s * dx + c * dy)
                for dx, dy in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))]


@dataclass
class TrafficLight:
    """A pole with three lamps (red top, yellow, green bottom) facing ``yaw_deg``.

    ``schedule``: [t, state] pairs, state one of red, yellow, green, off; it holds the last
    state, or with ``period_s`` repeats the schedule.
    """

    position: list[float] = opt(factory=lambda: [1.5, 0.3], lo=-100.0, hi=100.0)
    yaw_deg: float = opt(180.0, lo=-360.0, hi=360.0)
    height: float = opt(0.25, lo=0.02, hi=10.0, doc="centre of the middle lamp above the floor")
    lamp_radius: float = opt(0.02, lo=0.003, hi=1.0)
    schedule: list[list[str | float]] = opt(factory=lambda: [[0.0, "green"]])
    period_s: float | None = opt(None, lo=0.1, hi=36000.0)
    name: str | None = None
    hidden: bool = False

    def validate(self, ctx: Context, path: KeyPath) -> None:
        _check_point(ctx, path + ("position",), self.position)
        last = -1.0
        for i, entry in enumerate(self.schedule):
            where = path + ("schedule", i)
            if len(entry) != 2 or not isinstance(entry[0], (int, float)) or entry[1] not in LIGHT_STATES:
                ctx.problem(where, f"needs [t, state] with state one of {', '.join(LIGHT_STATES)}")
            elif entry[0] < last:
                ctx.problem(where, "times must not go back")
            else:
                last = float(entry[0])
        if not self.schedule:
            ctx.problem(path + ("schedule",), "needs at least one [t, state]")


LIGHT_STATES = ("red", "yellow", "green", "off")


@dataclass
class Event:
    """At ``at`` seconds: show or hide a named object, start a ball's path, or push the robot."""

    at: float = opt(0.0, lo=0.0, hi=36000.0)
    show: str | None = None
    hide: str | None = None
    start: str | None = opt(None, doc="a ball: starts its path now")
    push: list[float] | None = opt(None, lo=-10.0, hi=10.0,
                                   doc="[dx, dy, dtheta_deg] in the robot's frame; the wheels roll with it")

    def validate(self, ctx: Context, path: KeyPath) -> None:
        actions = [a for a in ("show", "hide", "start", "push") if getattr(self, a) is not None]
        if len(actions) != 1:
            ctx.problem(path, "needs exactly one of show, hide, start, push")
        if self.push is not None:
            _check_point(ctx, path + ("push",), self.push, 3)


@dataclass
class WorldFile:
    floor: Floor = opt(factory=Floor)
    tape: list[Tape] = opt(factory=list)
    balls: list[Ball] = opt(factory=list)
    cards: list[Card] = opt(factory=list)
    walls: list[Wall] = opt(factory=list)
    boxes: list[Box] = opt(factory=list)
    traffic_lights: list[TrafficLight] = opt(factory=list)
    events: list[Event] = opt(factory=list)
    description: str = ""
    source: str = opt("<world>", doc="set by the loader: the file it came from")

    def validate(self, ctx: Context, path: KeyPath) -> None:
        names: dict[str, str] = {}
        for kind in ("tape", "balls", "cards", "walls", "boxes", "traffic_lights"):
            for i, obj in enumerate(getattr(self, kind)):
                if obj.name is None:
                    continue
                if obj.name in names:
                    ctx.problem(path + (kind, i, "name"), f"name {obj.name!r} already used by {names[obj.name]}")
                names[obj.name] = f"{kind}[{i}]"
        balls = {b.name for b in self.balls if b.name}
        for i, e in enumerate(self.events):
            for action in ("show", "hide", "start"):
                target = getattr(e, action)
                if target is None:
                    continue
                if target not in names:
                    ctx.problem(path + ("events", i, action), f"no object named {target!r}")
                elif action == "start" and target not in balls:
                    ctx.problem(path + ("events", i, action), f"{target!r} is not a ball")

    def named(self) -> dict[str, object]:
        out: dict[str, object] = {}
        for kind in ("tape", "balls", "cards", "walls", "boxes", "traffic_lights"):
            for obj in getattr(self, kind):
                if obj.name is not None:
                    out[obj.name] = obj
        return out


def load_world(path: str | Path) -> WorldFile:
    """Load and validate a world file; ConfigError lists every problem as ``file:line: key: what``."""
    from rovi.config import load_typed

    world = load_typed(path, WorldFile, "world", reserved=("source",))
    world.source = str(path)
    return world
