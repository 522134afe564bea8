"""Numbers a scenario's criteria test, computed from the world's truth records.

Each metric is ``fn(run, criterion) -> float`` registered under its name. Series metrics give
one value per record in the criterion's time window and the criterion's ``stat`` reduces them
(``final`` = the last); the others ignore ``stat``. Units are in each docstring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from rovi.world.scenario import Criterion

METRICS: dict[str, Callable[["Run", Criterion], float]] = {}


@dataclass
class Run:
    """What a finished run left for its metrics: truth records, events and collisions."""

    records: list[dict]
    events: list[dict] = field(default_factory=list)
    collisions: list[dict] = field(default_factory=list)
    world: object = None
    config: object = None  # the daemon Config
    extra: dict = field(default_factory=dict)


def metric(fn: Callable[[Run, Criterion], float]) -> Callable[[Run, Criterion], float]:
    METRICS[fn.__name__] = fn
    return fn


def window(run: Run, c: Criterion) -> list[dict]:
    return [r for r in run.records if r["t"] >= c.after_s and (c.until_s is None or r["t"] <= c.until_s)]


def reduce(values: list[float], stat: str) -> float:
    if stat == "count":
        return float(len(values))
    if not values:
        return math.nan
    if stat == "final":
        return float(values[-1])
    if stat.startswith("p"):
        return float(np.percentile(values, float(stat[1:])))
    return float({"mean": np.mean, "max": np.max, "min": np.min, "sum": np.sum}[stat](values))


def _series(run: Run, c: Criterion, fn: Callable[[dict], float | None]) -> float:
    values = [v for v in (fn(r) for r in window(run, c)) if v is not None]
    return reduce(values, c.stat)


@metric
def collisions(run: Run, c: Criterion) -> float:
    """Count of moves refused because the robot's footprint would enter a wall or box, in the window."""
    return float(sum(1 for e in run.collisions if e["t"] >= c.after_s and (c.until_s is None or e["t"] <= c.until_s)))


@metric
def distance_m(run: Run, c: Criterion) -> float:
    """Metres the true pose travelled in the window."""
    recs = window(run, c)
    return float(sum(math.hypot(b["x"] - a["x"], b["y"] - a["y"]) for a, b in zip(recs, recs[1:])))


@metric
def target_offset_x(run: Run, c: Criterion) -> float:
    """|horizontal offset| of the named ball's centre from the image centre, as a fraction of half the width
    (0 centred, 1 at the edge); a ball out of view counts as 1."""
    def value(r: dict) -> float:
        t = r["targets"].get(c.target)
        return 1.0 if t is None or not t[2] else min(1.0, abs(t[0]))
    return _series(run, c, value)


@metric
def target_offset(run: Run, c: Criterion) -> float:
    """max(|x|, |y|) offset of the named ball's centre from the image centre, fractions of the half-size; 1 out of view."""
    def value(r: dict) -> float:
        t = r["targets"].get(c.target)
        return 1.0 if t is None or not t[2] else min(1.0, max(abs(t[0]), abs(t[1])))
    return _series(run, c, value)


@metric
def target_distance_m(run: Run, c: Criterion) -> float:
    """Metres from the camera to the named ball's centre (along the optical axis); records with it out of view skipped."""
    return _series(run, c, lambda r: r["targets"][c.target][3] if c.target in r["targets"] and r["targets"][c.target][2]
                   else None)


@metric
def speed_mps(run: Run, c: Criterion) -> float:
    """True speed over each record step, m/s."""
    recs = window(run, c)
    return reduce([math.hypot(b["x"] - a["x"], b["y"] - a["y"]) / max(b["t"] - a["t"], 1e-6)
                   for a, b in zip(recs, recs[1:])], c.stat)


@metric
def sonar_mm(run: Run, c: Criterion) -> float:
    """The true sonar distance the world gave the backend, mm."""
    return _series(run, c, lambda r: r["sonar_mm"])


@metric
def beeps(run: Run, c: Criterion) -> float:
    """Beeps the buzzer sounded in the window (from the backend's state)."""
    recs = window(run, c)
    return float(recs[-1]["beeps"] - recs[0]["beeps"]) if len(recs) > 1 else 0.0


@metric
def final_x(run: Run, c: Criterion) -> float:
    """True x at the end of the window, metres."""
    return float(window(run, c)[-1]["x"])


@metric
def final_y(run: Run, c: Criterion) -> float:
    """True y at the end of the window, metres."""
    return float(window(run, c)[-1]["y"])


@metric
def heading_change_deg(run: Run, c: Criterion) -> float:
    """Net true heading change across the window, degrees (unwrapped)."""
    recs = window(run, c)
    th = np.unwrap([r["theta"] for r in recs]) if recs else [0.0]
    return float(math.degrees(th[-1] - th[0]))


@metric
def odometry_error_m(run: Run, c: Criterion) -> float:
    """|odometry position - true position|, metres, per record."""
    return _series(run, c, lambda r: math.hypot(r["odo"][0] - r["x"], r["odo"][1] - r["y"]) if r["odo"] else None)


@metric
def steps(run: Run, c: Criterion) -> float:
    """Physics steps recorded in the window (to check the world kept running)."""
    return float(len(window(run, c)))


def evaluate(run: Run, criteria: list[Criterion]) -> list[dict]:
    out = []
    for c in criteria:
        try:
            value = METRICS[c.metric](run, c)
        except (KeyError, IndexError, TypeError) as exc:  # e.g. a target never seen: the criterion fails, named
            value, note = math.nan, f"{type(exc).__name__}: {exc}"
        else:
            note = ""
        ok = not math.isnan(value) and (c.min is None or value >= c.min) and (c.max is None or value <= c.max)
        item = {"criterion": c.label, "value": None if math.isnan(value) else round(value, 4), "ok": ok}
        if c.min is not None:
            item["min"] = c.min
        if c.max is not None:
            item["max"] = c.max
        if note:
            item["error"] = note
        out.append(item)
    return out
