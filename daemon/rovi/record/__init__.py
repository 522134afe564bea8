"""MCAP recording (writer, channels) and replay of what the robot saw and decided."""

from __future__ import annotations

from pathlib import Path

from rovi.errors import ConfigError


def record_to(config, path: str) -> None:
    """``--record FILE`` (rovi run, rovi world run): record on, to FILE (split files FILE-0001.mcap... when
    record.split_* says so). A missing folder is a usage error (exit 2) before anything opens."""
    target = Path(path).expanduser().resolve()
    if not target.parent.is_dir():
        raise ConfigError([f"--record: folder not found: {target.parent}"])
    if target.is_dir():
        raise ConfigError([f"--record: {target} is a folder; give a file name"])
    config.record.enabled = True
    config.record.path = str(target)
