"""``rovi world run``: the unchanged daemon, closed loop in a world, judged by a scenario's criteria.

The daemon is the one ``rovi run`` starts (same Daemon, same pipeline); only its config is
adjusted: the link goes to the chosen backend (the Python emulator or the real firmware in
simavr), the camera renders the scenario's world, and the truth log is kept for the metrics.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rovi.config import Config, load_config
from rovi.errors import ConfigError
from rovi.world.metrics import Run, evaluate
from rovi.world.scenario import Scenario

log = logging.getLogger("rovi.world")

WALL_LIMIT_FACTOR = 4  # a backend at a quarter of real time or slower: the run is abandoned, not waited out


@dataclass
class Result:
    scenario: str
    backend: str
    seed: int
    passed: bool
    criteria: list[dict]
    world_s: float
    figures: dict = field(default_factory=dict)
    plot: str | None = None
    error: str | None = None

    def to_json(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if v is not None}


def scenario_config(scenario: Scenario, backend: str, seed: int | None = None, log_path: str | None = None) -> Config:
    config = load_config(scenario.config)
    if config.camera.source != "world" or config.world is None:
        raise ConfigError(f"{scenario.config}:1: camera.source: a scenario's config needs source: world")
    config.link.port = backend
    config.world.file = str(Path(scenario.world).resolve())
    if scenario.start is not None:
        config.world.start = list(scenario.start)
    seed = seed if seed is not None else scenario.seed
    if seed is not None:
        config.world.seed = seed
    config.world.log = log_path
    return config


class _Recorder:
    """Frames as the daemon saw them, to an MP4, without slowing the capture thread much."""

    def __init__(self, path: str, fps: float, size: tuple[int, int]):
        import cv2

        self.writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
        if not self.writer.isOpened():
            raise ConfigError(f"{path}:1: video: cannot write an MP4 here")

    def wrap(self, source) -> None:
        read = source.read

        def read_and_record():
            frame = read()
            self.writer.write(frame)
            return frame

        source.read = read_and_record

    def close(self) -> None:
        self.writer.release()


def run_scenario(scenario: Scenario, backend: str = "emulator", seed: int | None = None, plot: str | None = None,
                 video: str | None = None, log_path: str | None = None, duration_s: float | None = None,
                 signals: bool = False, record: str | None = None) -> Result:
    """Run the daemon on the scenario's world; ``signals``: SIGTERM/SIGINT end the run (the CLI's choice);
    ``record``: an MCAP file to record the run to (rovi.record)."""
    from rovi.capture.world import WorldSource
    from rovi.service.daemon import Daemon

    config = scenario_config(scenario, backend, seed, log_path)
    if record is not None:
        from rovi.record import record_to

        record_to(config, record)
    source = WorldSource(config)
    timings: list[float] = []
    render = source.sim.frame

    def timed_frame():
        t0 = time.perf_counter()
        frame = render()
        timings.append((time.perf_counter() - t0) * 1000)
        return frame

    source.sim.frame = timed_frame
    recorder = None
    if video:
        recorder = _Recorder(video, config.camera.fps, (config.camera.width, config.camera.height))
        recorder.wrap(source)
    daemon = Daemon(config, source=source)
    if signals:
        daemon.install_signal_handlers()
    duration = duration_s or scenario.duration_s
    error = None
    try:
        daemon.start()
        threading.Thread(target=_stop_at, args=(daemon, source.sim, duration), daemon=True).start()
        status = daemon.run()
        if status != 0:
            error = f"daemon exited {status} ({daemon.exit_reason})"
    finally:
        if recorder is not None:
            recorder.close()
    sim = source.sim
    if sim.error and not error:
        error = f"world: {sim.error}"
    if daemon.exit_reason not in ("duration", "") and not error:
        error = f"stopped early: {daemon.exit_reason}"
    run = Run(sim.records, sim.events, sim.collisions, sim.world, config)
    criteria = evaluate(run, scenario.criteria)
    world_s = sim.records[-1]["t"] if sim.records else 0.0
    stats = daemon.stats.summary(daemon.slot.dropped, reset_rate=False)
    figures = {
        "frames": stats.frames,
        "latency_p99_ms": round(stats.p99_ms, 2),
        "render_ms_p50": round(float(np.percentile(timings, 50)), 2) if timings else None,
        "render_ms_p99": round(float(np.percentile(timings, 99)), 2) if timings else None,
        "physics_steps": sim.steps,
        "physics_hz": round(sim.steps / world_s, 1) if world_s else 0.0,
        "physics_late": sim.late_steps,
        "collisions": len(sim.collisions),
        "distance_m": round(sim.plant.distance_m, 3),
        "final_pose": [round(sim.plant.pose.x, 3), round(sim.plant.pose.y, 3),
                       round(math.degrees(sim.plant.pose.theta), 1)],
        "events": len(sim.events),
    }
    if len(sim.records) > 1 and sim.records[-1]["wall"] > sim.records[0]["wall"]:
        # World (the backend's) time over wall time: below 1 the firmware ran slower than real time
        # (simavr on a busy host), and the whole run was stretched to match it.
        first, last = sim.records[0], sim.records[-1]
        figures["mcu_time_ratio"] = round((last["t"] - first["t"]) / (last["wall"] - first["wall"]), 3)
    if sim.records and sim.records[-1].get("odo"):
        last = sim.records[-1]
        figures["odometry_error_m"] = round(math.hypot(last["odo"][0] - last["x"], last["odo"][1] - last["y"]), 4)
    if run.extra:
        figures["seen"] = run.extra  # what move/servo metrics read off the run, to compare with expectations
    result = Result(scenario.name, backend, config.world.seed, error is None and all(c["ok"] for c in criteria),
                    criteria, round(world_s, 2), figures, error=error)
    if plot:
        write_plot(plot, sim.world, sim.records, sim.events, sim.collisions,
                   f"{scenario.name} on {backend}, seed {config.world.seed}: {'PASS' if result.passed else 'FAIL'}")
        result.plot = plot
    return result


def _stop_at(daemon, sim, duration: float, poll_s: float = 0.02) -> None:
    """End the run when world time reaches ``duration``; give up if it crawls (a backend that stopped)."""
    start = time.monotonic()
    while not daemon.exit_reason:
        if sim.now() >= duration:
            daemon.request_stop("duration")
            return
        if time.monotonic() - start > WALL_LIMIT_FACTOR * duration + 30:
            daemon.request_stop("world time stalled")
            return
        time.sleep(poll_s)


def write_plot(path: str, world, records, events, collisions, title: str = "") -> None:
    import cv2

    from rovi.world.plot import draw

    if not cv2.imwrite(path, draw(world, records, events, collisions, title)):
        raise ConfigError(f"{path}:1: plot: cannot write the PNG")


def read_log(path: str) -> list[dict]:
    with open(path, encoding="utf-8") as f:
        return [json.loads(line) for line in f if line.strip()]
