"""``rovi world``: run a scenario closed loop in the simulated world, list scenarios, plot a truth log."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("world", help="run the daemon closed loop in a simulated world",
                            description="Scenarios are examples/scenarios/NAME.yaml (or a path): a world file, "
                            "a daemon config and pass criteria. Exit 0 when every criterion holds, 1 when not.")
    cmds = parser.add_subparsers(dest="world_command", metavar="COMMAND", required=True)
    run = cmds.add_parser("run", help="run one scenario and judge it")
    run.add_argument("scenario", help="a shipped scenario's name (rovi world list) or a scenario file")
    run.add_argument("--backend", choices=("emulator", "simavr"), default="emulator",
                     help="the firmware: the Python emulator or the real ELF in simavr")
    run.add_argument("--seed", type=_count, default=None, help="world seed (noise, slip)")
    run.add_argument("--duration", type=_seconds, default=None, help="override the scenario's world seconds")
    run.add_argument("--json", action="store_true", help="print the result as one JSON object")
    run.add_argument("--plot", metavar="PNG", help="write the top-down picture of the run")
    run.add_argument("--video", metavar="MP4", help="write what the camera saw")
    run.add_argument("--log", metavar="JSONL", help="write the truth log (one JSON record per physics step)")
    run.add_argument("-v", "--verbose", action="store_true", help="the daemon's INFO log on stderr")
    run.set_defaults(func=_run)
    lst = cmds.add_parser("list", help="the shipped scenarios")
    lst.add_argument("--json", action="store_true")
    lst.add_argument("--metrics", action="store_true", help="list the metrics criteria may use")
    lst.set_defaults(func=_list)
    plot = cmds.add_parser("plot", help="draw a truth log (rovi world run --log) over its world")
    plot.add_argument("world", help="the world file")
    plot.add_argument("log", help="the truth log (JSON lines)")
    plot.add_argument("-o", "--output", required=True, metavar="PNG")
    plot.set_defaults(func=_plot)


def _count(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError("must be >= 0")
    return value


def _seconds(text: str) -> float:
    value = float(text)
    if not 0 < value <= 3600:  # also refuses nan
        raise argparse.ArgumentTypeError("must be in (0, 3600]")
    return value


def _run(args: argparse.Namespace) -> int:
    from rovi.service import logs
    from rovi.world.runner import run_scenario
    from rovi.world.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    logs.setup("INFO" if args.verbose else "WARNING", "stderr")
    result = run_scenario(scenario, args.backend, args.seed, args.plot, args.video, args.log, args.duration, signals=True)
    if args.json:
        print(json.dumps(result.to_json()), flush=True)
    else:
        verdict = "PASS" if result.passed else "FAIL"
        print(f"{result.scenario} on {result.backend} (seed {result.seed}, {result.world_s:.1f} s): {verdict}")
        for c in result.criteria:
            bound = " ".join(f"{k} {c[k]}" for k in ("min", "max") if k in c)
            print(f"  {'ok  ' if c['ok'] else 'FAIL'} {c['criterion']} = {c['value']} ({bound})"
                  + (f" [{c['error']}]" if "error" in c else ""))
        if result.error:
            print(f"  error: {result.error}")
        print("  " + ", ".join(f"{k} {v}" for k, v in result.figures.items()))
        if result.plot:
            print(f"  plot: {result.plot}")
    return 0 if result.passed else 1


def _list(args: argparse.Namespace) -> int:
    if args.metrics:
        from rovi.world.metrics import METRICS

        items = {name: (fn.__doc__ or "").split("\n")[0] for name, fn in sorted(METRICS.items())}
        print(json.dumps(items) if args.json else "\n".join(f"{k}: {v}" for k, v in items.items()))
        return 0
    from rovi.errors import ConfigError
    from rovi.world.scenario import load_scenario, scenario_dirs

    rows = []
    for d in scenario_dirs():
        for path in sorted(d.glob("*.yaml")):
            try:
                s = load_scenario(str(path))
                rows.append({"name": path.stem, "description": s.description, "duration_s": s.duration_s,
                             "backends": s.backends})
            except ConfigError as exc:
                rows.append({"name": path.stem, "error": exc.problems[0]})
    if args.json:
        print(json.dumps(rows))
    else:
        for r in rows:
            print(f"{r['name']:<24} {r.get('description') or r.get('error', '')}")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from rovi.world.model import load_world
    from rovi.world.runner import read_log, write_plot

    try:
        records = read_log(args.log)
    except (OSError, ValueError) as exc:
        print(f"rovi world plot: {args.log}: {exc}", file=sys.stderr)
        return 2
    write_plot(args.output, load_world(args.world), records, [], [])
    print(args.output)
    return 0
