"""Find the data files rovi reads at run time: thresholds and example configs.

An installed package carries copies under rovi/data/ (see setup.py); a source checkout or an
editable install reads the top-level folders directly, so edits there take effect at once.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
_SOURCE_ROOT = _PACKAGE.parent.parent  # daemon/rovi -> repository root


def data_path(folder: str, name: str) -> Path:
    """Path of ``folder/name`` (e.g. ``thresholds``, ``lab.yaml``); FileNotFoundError if absent."""
    for base in (_SOURCE_ROOT / folder, _PACKAGE / "data" / folder):
        candidate = base / name
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"{folder}/{name}: not found in the source tree or the installed package")


def data_dir(folder: str) -> Path:
    for base in (_SOURCE_ROOT / folder, _PACKAGE / "data" / folder):
        if base.is_dir():
            return base
    raise FileNotFoundError(f"{folder}: not found in the source tree or the installed package")
