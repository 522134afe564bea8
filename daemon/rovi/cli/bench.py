"""``rovi bench TARGET``: benchmarks that print figures as one JSON object (never pass/fail)."""

from __future__ import annotations

import argparse
import importlib
import json

# target -> module with run(args) -> dict; imported only when that target runs
TARGETS = {
    "link": "rovi.link.bench",
    "firmware": "rovi.link.simavr_bench",
    "vision": "rovi.vision.bench",
    "pipeline": "rovi.service.bench",
    "world": "rovi.world.bench",
    "pid": "rovi.link.pid_bench",
}


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("bench", help="run a benchmark and print its figures")
    targets = parser.add_subparsers(dest="target", metavar="TARGET", required=True)
    for name, module_name in TARGETS.items():
        tparser = targets.add_parser(name, help=f"benchmark the {name}")
        tparser.add_argument("--json", action="store_true", help="print one JSON object (default: indented)")
        tparser.add_argument("--frames", type=int, default=None, help="frames or iterations to time")
        tparser.add_argument("--seconds", type=float, default=None, help="duration of timed runs")
        tparser.add_argument("--baud", type=int, action="append", default=None, help="baud rate(s)")
        tparser.set_defaults(func=_run, module_name=module_name)


def _run(args: argparse.Namespace) -> int:
    module = importlib.import_module(args.module_name)
    figures = module.run(args)
    print(json.dumps(figures, indent=None if args.json else 2, sort_keys=True))
    return 0
