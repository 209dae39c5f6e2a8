"""`drift-testbed run SCENARIO --out DIR`: run a scenario, write metrics, series and plots."""

from __future__ import annotations

import sys
from pathlib import Path

from controller.errors import ConfigError
from drift_testbed import scenario as scenario_mod
from drift_testbed.commands.args import output_file, output_folder
from drift_testbed.commands.args import path as args_path
from drift_testbed.progress import Progress
from drift_testbed.runs.convergence import run_convergence_scenario
from drift_testbed.runs.drift import run_drift_scenario
from drift_testbed.viz.rerun.observer import make_observer


def register(sub) -> None:
    p = sub.add_parser("run", help="run a scenario (built-in name or .toml path)")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--out", type=args_path, default=None,
                   help="output folder (default: runs/<scenario>)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scenario field, e.g. nmpc.horizon_steps=80 (repeatable)")
    p.add_argument("--plant", default=None, metavar="NAME",
                   help="run on another registered plant (drift-testbed list --plants); "
                        "[plant] fields it shares are kept, the others dropped")
    p.add_argument("--controller", default=None, metavar="NAME",
                   help="use another registered controller (drift-testbed list --controllers)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--no-plots", action="store_true",
                   help="skip the PNG figures (metrics, time series and states are written)")
    p.add_argument("--record", type=args_path, default=None, metavar="FILE.rrd",
                   help="write a Rerun recording (headless); convergence runs write one "
                        "file per initial state, FILE-<n>.rrd")
    p.add_argument("--spawn", action="store_true", help="open a Rerun viewer and stream to it")
    p.add_argument("--connect", default=None, metavar="URL",
                   help="stream to a running Rerun viewer")
    p.set_defaults(func=main)


def main(args) -> int:
    notes: list[str] = []
    sc = scenario_mod.load(args.scenario, args.set, plant=args.plant,
                           controller=args.controller, notes=notes)
    for note in notes:
        print(f"drift-testbed run: note: {note}", file=sys.stderr)
    # the run folder is --out or runs/<name> (a checked name): nothing is written
    # elsewhere, and it is created only when there is something to write
    out = output_folder(args.out or Path("runs") / sc.name)
    if args.record is not None:
        output_file(args.record, (".rrd",), "--record")
        # the user named this file: its folder may be new (e.g. inside --out)
        args.record.parent.mkdir(parents=True, exist_ok=True)
    progress = Progress(f"run {sc.name}", enabled=not args.quiet)
    if sc.kind == "convergence":
        return run_convergence_scenario(sc, out, progress,
                                        observer_factory=_observer_factory(args),
                                        plots=not args.no_plots)

    return run_drift_scenario(sc, out, progress, observer=_observer(args, args.record),
                              plots=not args.no_plots)


def _observer(args, record):
    if not (record or args.spawn or args.connect):
        return None
    try:
        return make_observer(record=record, spawn=args.spawn, connect=args.connect)
    except (ConfigError, ImportError) as exc:
        print(f"drift-testbed run: warning: Rerun logging disabled: {exc}", file=sys.stderr)
        return None


def _observer_factory(args):
    """One observer per convergence run: its own file FILE-<n>.rrd, or its own recording in
    the viewer."""
    if not (args.record or args.spawn or args.connect):
        return None

    def factory(index: int, name: str):
        record = None
        if args.record is not None:
            record = args.record.with_name(f"{args.record.stem}-{index}{args.record.suffix}")
        return _observer(args, record)

    return factory
