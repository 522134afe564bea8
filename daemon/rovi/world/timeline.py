"""What the world holds at time t: events fired, objects shown or hidden, balls along their paths.

Pure: time is an argument, so the renderer, the plant and the tests ask the same question and
get the same answer.
"""

from __future__ import annotations

from dataclasses import dataclass

from rovi.world.model import Ball, Box, Card, Event, Tape, TrafficLight, Wall, WorldFile


@dataclass(frozen=True, slots=True)
class Snapshot:
    t: float
    tape: tuple[Tape, ...]
    balls: tuple[tuple[Ball, tuple[float, float]], ...]  # visible balls and where they are now
    cards: tuple[Card, ...]
    walls: tuple[Wall, ...]
    boxes: tuple[Box, ...]
    lights: tuple[tuple[TrafficLight, str], ...]  # visible lights and their state now
    floor_version: int  # changes whenever tape or flat cards appear or vanish (the floor texture is stale)


class Timeline:
    def __init__(self, world: WorldFile):
        self.world = world
        self._pending = sorted(world.events, key=lambda e: e.at)
        self._hidden = {id(o) for kind in ("tape", "balls", "cards", "walls", "boxes", "traffic_lights")
                        for o in getattr(world, kind) if o.hidden}
        self._started: dict[int, float] = {id(b): 0.0 for b in world.balls if b.moving}
        self._named = world.named()
        self.floor_version = 0

    def advance(self, t: float) -> list[Event]:
        """Fire the events due by ``t`` (in order) and return them; pushes are for the plant to apply."""
        fired = []
        while self._pending and self._pending[0].at <= t:
            e = self._pending.pop(0)
            fired.append(e)
            target = e.show or e.hide or e.start
            obj = self._named.get(target) if target else None
            if obj is None:
                continue
            if e.start:
                self._started[id(obj)] = e.at
            elif e.show:
                self._hidden.discard(id(obj))
            else:
                self._hidden.add(id(obj))
            if isinstance(obj, Tape) or (isinstance(obj, Card) and not obj.upright):
                self.floor_version += 1
        return fired

    def visible(self, obj) -> bool:
        return id(obj) not in self._hidden

    def snapshot(self, t: float) -> Snapshot:
        w = self.world
        shown = lambda items: tuple(o for o in items if self.visible(o))  # noqa: E731
        return Snapshot(t, shown(w.tape), tuple((b, self.ball_position(b, t)) for b in w.balls if self.visible(b)),
                        shown(w.cards), shown(w.walls), shown(w.boxes),
                        tuple((lt, light_state(lt, t)) for lt in w.traffic_lights if self.visible(lt)),
                        self.floor_version)

    def ball_position(self, ball: Ball, t: float) -> tuple[float, float]:
        start = self._started.get(id(ball))
        if start is None or not ball.path:
            return (ball.position[0], ball.position[1])
        return path_position(ball, t - start)


def path_position(ball: Ball, t: float) -> tuple[float, float]:
    """Where a ball is ``t`` seconds after its path started: from ``position`` to the first waypoint, then on."""
    points = [(0.0, ball.position[0], ball.position[1])] + [(w[0], w[1], w[2]) for w in ball.path]
    end = points[-1][0]
    if ball.loop and end > 0:
        t = t % end
    if t <= 0:
        return points[0][1:]
    for (t0, x0, y0), (t1, x1, y1) in zip(points, points[1:]):
        if t <= t1:
            f = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
            return (x0 + (x1 - x0) * f, y0 + (y1 - y0) * f)
    return points[-1][1:]


def light_state(light: TrafficLight, t: float) -> str:
    if light.period_s:
        t = t % light.period_s
    state = str(light.schedule[0][1])
    for at, s in light.schedule:
        if float(at) <= t:
            state = str(s)
    return state
