"""Frame-to-frame identity for detections: nearest match within a gate, forget after misses.

The seeds keep following the target nearest to where it was last seen (within 100 px) and
give up after 10 frames without it; Pixy2 reports a block's index and age. A Tracker does
both for a set of points per frame.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Iterator


@dataclass
class Track:
    track_id: int
    center: tuple[float, float]
    age: int = 1  # frames since the track began, this one included
    misses: int = 0  # consecutive frames without a match


class Tracker:
    def __init__(self, gate: float = 100.0, forget: int = 10):
        self.gate = gate
        self.forget = forget
        self.tracks: list[Track] = []

    def update(self, centers: list[tuple[float, float] | None], ids: Iterator[int]) -> list[tuple[int, int]]:
        """Match this frame's centres to tracks; returns (track id, age) per centre.

        Pairs are taken closest first, so two blobs never share a track; an unmatched
        centre starts a track with an id drawn from ``ids``.
        """
        if not self.tracks and not centers:
            return []
        matched = self._match(centers)
        used = {id(t) for t in matched.values()}
        for track in self.tracks:
            track.age += 1
            if id(track) not in used:
                track.misses += 1
        self.tracks = [t for t in self.tracks if t.misses <= self.forget]
        out = []
        for i, c in enumerate(centers):
            track = matched.get(i)
            if track is None:
                track = Track(next(ids), c or (0.0, 0.0))
                self.tracks.append(track)
            elif c is not None:
                track.center, track.misses = c, 0
            out.append((track.track_id, track.age))
        return out

    def _match(self, centers: list[tuple[float, float] | None]) -> dict[int, Track]:
        """Centre index -> the track it continues."""
        if len(centers) == 1 and centers[0] is not None:
            # the usual case (one blob per colour): its nearest track, the first of equals, as below
            c = centers[0]
            nearest = min(self.tracks, key=lambda t: math.dist(c, t.center), default=None)
            return {0: nearest} if nearest is not None and math.dist(c, nearest.center) <= self.gate else {}
        pairs = sorted(
            (math.dist(c, t.center), i, j)
            for i, c in enumerate(centers) if c is not None
            for j, t in enumerate(self.tracks)
        )
        matched: dict[int, Track] = {}
        used: set[int] = set()
        for distance, i, j in pairs:
            if distance > self.gate:
                break
            if i in matched or j in used:
                continue
            matched[i] = self.tracks[j]
            used.add(j)
        return matched


def id_source(start: int = 1) -> Iterator[int]:
    return itertools.count(start)
