"""When may the daemon tell systemd it is alive? Only while the pipeline makes progress.

Progress means the pipeline thread ticked since the last check, and the camera either delivered a
frame recently or is known lost (the capture thread is busy reopening it, which needs no restart).
A camera that claims to be fine but has sent nothing for a while is wedged (a V4L2 read that never
returns): only a restart fixes that, so the watchdog pings stop. A camera lost for longer than
``gone_s`` (0 = never) is taken as gone for good: the pings stop too, so systemd restarts rovi
(a fresh process re-enumerates the device, and ``systemctl status`` counts the restarts).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Verdict:
    alive: bool  # send WATCHDOG=1
    events: list[str]  # changes since the last check: pipeline_stalled/resumed, camera_stalled/gone/resumed


class ProgressWatch:
    def __init__(self, pipeline_stall_s: float, capture_stall_s: float, now: float, gone_s: float = 0.0):
        self.pipeline_stall_s = pipeline_stall_s
        self.capture_stall_s = capture_stall_s
        self.gone_s = gone_s
        self._ticks = self._frames = -1
        self._ticked = self._framed = now
        self._lost_since: float | None = None
        self.pipeline_stalled = False
        self.camera_stalled = False
        self.camera_gone = False

    def check(self, now: float, ticks: int, frames: int, camera_ok: bool) -> Verdict:
        events: list[str] = []
        ticked = ticks != self._ticks
        if ticked:
            self._ticks, self._ticked = ticks, now
        framed = frames != self._frames
        if framed:
            self._frames, self._framed = frames, now
        elif not camera_ok and not self.camera_stalled:
            self._framed = now  # known lost and being reopened; once stalled, only a frame clears it
        if camera_ok or framed:
            self._lost_since = None
        elif self._lost_since is None:
            self._lost_since = now
        gone = bool(self.gone_s) and self._lost_since is not None and now - self._lost_since > self.gone_s
        if gone != self.camera_gone:
            self.camera_gone = gone
            events.append("camera_gone" if gone else "camera_resumed")
        pipeline_stalled = now - self._ticked > self.pipeline_stall_s
        camera_stalled = now - self._framed > self.capture_stall_s
        if pipeline_stalled != self.pipeline_stalled:
            self.pipeline_stalled = pipeline_stalled
            events.append("pipeline_stalled" if pipeline_stalled else "pipeline_resumed")
        if camera_stalled != self.camera_stalled:
            self.camera_stalled = camera_stalled
            events.append("camera_stalled" if camera_stalled else "camera_resumed")
        return Verdict(ticked and not pipeline_stalled and not camera_stalled and not gone, events)
