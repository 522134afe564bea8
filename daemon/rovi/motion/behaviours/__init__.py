"""Behaviour plug-ins, one module each; ``build_behaviours`` turns the config section into instances.

To add a behaviour: write ``rovi/motion/behaviours/NAME.py`` with a ``Behaviour`` subclass whose
``name = "NAME"``, decorate it with ``@register``, and list it under ``behaviours:`` in the config.
"""

from __future__ import annotations

import importlib
import importlib.util
import pkgutil
from typing import Any

from rovi.config.fields import Context, build, is_invalid
from rovi.motion.behaviour import Behaviour, Env

REGISTRY: dict[str, type[Behaviour]] = {}


def register(cls: type[Behaviour]) -> type[Behaviour]:
    REGISTRY[cls.name] = cls
    return cls


def known_behaviours() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(__path__))


def build_behaviours(section: Any, env: Env, ctx: Context, detectors: dict[str, Any],
                     path: tuple = ("behaviours",)) -> list[Behaviour]:
    """Instances in config order; problems (unknown names, bad params, missing detectors) go to ctx."""
    if section is None:
        return []
    if not isinstance(section, dict):
        ctx.problem(path, "expected a mapping of behaviour name -> parameters")
        return []
    out: list[Behaviour] = []
    for name, values in section.items():
        key = path + (str(name),)
        if importlib.util.find_spec(f"{__name__}.{name}") is None:
            ctx.problem(key, f"unknown behaviour (known: {', '.join(known_behaviours())})")
            continue
        importlib.import_module(f"{__name__}.{name}")
        cls = REGISTRY[name]
        params = build(cls.Params, values, key, ctx)
        if is_invalid(params):
            continue
        missing = [n for n in cls.needs_detectors if n not in detectors]
        for needed in missing:
            ctx.problem(key, f"needs the '{needed}' detector under detectors:")
        if not missing:
            cls.check_detectors(params, detectors, ctx, key)
        out.append(cls(params, env))
    return out
