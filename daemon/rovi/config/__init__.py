"""One YAML file configures the daemon; ``load_config`` validates all of it into typed sections.

Every problem is collected as ``file:line: key: what is wrong`` and raised together as one
ConfigError, before anything (camera, serial port) is opened.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rovi.config.fields import Context, build, is_invalid
from rovi.config.loader import Source, load_file, parse_text
from rovi.config.schema import (CameraConfig, ControlConfig, FleetConfig, LinkConfig, LoggingConfig, PidConfig,
                                PipelineConfig, RecordConfig, RobotConfig, SonarConfig, StatsConfig, WebConfig)
from rovi.errors import ConfigError

DEFAULT_PATH = "/etc/rovi/rovi.yaml"

SECTIONS: dict[str, type] = {
    "camera": CameraConfig,
    "link": LinkConfig,
    "robot": RobotConfig,
    "pid": PidConfig,
    "logging": LoggingConfig,
    "stats": StatsConfig,
    "pipeline": PipelineConfig,
    "sonar": SonarConfig,
    "control": ControlConfig,
    "web": WebConfig,
    "record": RecordConfig,
    "fleet": FleetConfig,
}
TOP_LEVEL = ("camera", "detectors", "behaviours", "link", "robot", "pid", "logging", "stats", "pipeline", "sonar", "world",
             "control", "web", "record", "fleet")


@dataclass
class Config:
    source: str
    camera: CameraConfig = field(default_factory=CameraConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    pid: PidConfig = field(default_factory=PidConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    stats: StatsConfig = field(default_factory=StatsConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    sonar: SonarConfig = field(default_factory=SonarConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    web: WebConfig = field(default_factory=WebConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    fleet: FleetConfig = field(default_factory=FleetConfig)
    world: Any = None  # rovi.world.config.WorldConfig when the config has a world: section
    detectors: list = field(default_factory=list)  # rovi.vision.base.Detector instances, config order
    behaviours: list = field(default_factory=list)  # rovi.motion.behaviour.Behaviour instances, config order

    @property
    def workers(self) -> int:
        return self.pipeline.workers or os.cpu_count() or 1


def from_source(src: Source) -> Config:
    from rovi.motion.behaviour import Env
    from rovi.motion.behaviours import build_behaviours
    from rovi.vision.base import build_detectors

    ctx = Context(src.locate, Path(src.name).resolve().parent)
    ctx.problems.extend(src.problems)
    data = src.data
    if data is None:
        raise ConfigError([*ctx.problems, f"{src.name}:1: config: the file is empty"])
    if not isinstance(data, dict):
        raise ConfigError([*ctx.problems, f"{src.name}:1: config: expected a mapping of sections, got {type(data).__name__}"])
    for key in data:
        if key not in TOP_LEVEL:
            ctx.problem((key,), f"unknown section (known: {', '.join(TOP_LEVEL)})")
    sections: dict[str, Any] = {}
    for name, cls in SECTIONS.items():
        value = build(cls, data.get(name), (name,), ctx)
        sections[name] = cls() if is_invalid(value) else value
    config = Config(source=src.name, **sections)
    if "world" in data or config.camera.source == "world":
        from rovi.world.config import WorldConfig  # the simulated world is optional: imported only when used

        world = build(WorldConfig, data.get("world"), ("world",), ctx)
        config.world = WorldConfig() if is_invalid(world) else world
        if config.camera.source == "world" and not is_invalid(world) and config.world.file is None:
            ctx.problem(("world",), "camera.source world needs world.file (a world file)")

    raw_detectors = data.get("detectors")
    if raw_detectors is not None and not isinstance(raw_detectors, dict):
        ctx.problem(("detectors",), "expected a mapping of detector name -> parameters")
    elif raw_detectors:
        try:
            config.detectors = build_detectors(raw_detectors, src.locate)
        except ConfigError as exc:
            ctx.problems.extend(exc.problems)
        if config.camera.calibration and not ctx.problems:
            _use_calibration(config)
    detectors_raw = raw_detectors if isinstance(raw_detectors, dict) else {}
    config.behaviours = build_behaviours(data.get("behaviours"), Env(config.robot, config.pid, config.sonar), ctx, detectors_raw)
    if ctx.problems:
        raise ConfigError(sorted(ctx.problems, key=_line_of))  # read like the file, top to bottom
    return config


def _use_calibration(config: Config) -> None:
    """camera.calibration reaches every detector that takes one (the AprilTag pose) without its own."""
    from rovi.vision.calibration import load_calibration

    calibration = load_calibration(config.camera.calibration)
    for detector in config.detectors:
        hook = getattr(detector, "use_calibration", None)
        if hook is not None:
            hook(calibration)


def _line_of(problem: str) -> int:
    match = re.match(r"[^:]*:(\d+):", problem)
    return int(match.group(1)) if match else 0


def load_typed(path: str | os.PathLike, cls: type, what: str, reserved: tuple[str, ...] = (),
               section: str | None = None) -> Any:
    """A YAML file as one typed dataclass ``cls`` (a world file, a scenario); ConfigError lists every problem.

    ``reserved``: fields the loader sets itself, refused in the file. ``section``: only that top-level key
    of the file is built (``rovi fleet -c`` reads a config's fleet: section and nothing else).
    """
    src = load_file(path)
    ctx = Context(src.locate, Path(src.name).resolve().parent)
    ctx.problems.extend(src.problems)
    data = src.data if src.data is not None else {}
    if section is not None:
        data = data.get(section) if isinstance(data, dict) else None
    for key in reserved:
        if isinstance(data, dict) and key in data:
            ctx.problem((key,), "reserved key")
    value = build(cls, data, (section,) if section is not None else (), ctx)
    if ctx.problems or is_invalid(value):
        raise ConfigError(ctx.problems or [f"{src.name}:1: {what}: invalid"])
    return value


def load_config(path: str | os.PathLike) -> Config:
    """Load and validate ``path``; ConfigError lists every problem."""
    return from_source(load_file(path))


def load_text(text: str, name: str = "<config>") -> Config:
    return from_source(parse_text(text, name))
