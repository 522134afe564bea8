"""Load a YAML file and keep where each key was written, for ``file:line`` error messages.

``load(path)`` returns the data and ``locate(key_path) -> "file:line"``. A key path that is
not in the file points at the deepest part of it that is (or line 1), so a missing key is
still reported next to its parent.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import yaml

from rovi.errors import ConfigError

Locate = Callable[[tuple[str, ...]], str]


def load(path: Path | str) -> tuple[Any, Locate]:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from exc
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 1
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"{path}:{line}: invalid YAML: {problem}") from exc
    lines: dict[tuple[str, ...], int] = {}
    if node is not None:
        _walk(node, (), lines)

    def locate(key_path: tuple[str, ...]) -> str:
        key_path = tuple(str(k) for k in key_path)
        while key_path and key_path not in lines:
            key_path = key_path[:-1]
        return f"{path}:{lines.get(key_path, 1)}"

    return data, locate


def _walk(node: yaml.Node, prefix: tuple[str, ...], lines: dict[tuple[str, ...], int]) -> None:
    lines.setdefault(prefix, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            path = prefix + (str(key.value),)
            lines[path] = key.start_mark.line + 1
            _walk(value, path, lines)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _walk(item, prefix + (str(i),), lines)
