"""`drift-testbed run SCENARIO --out DIR`: run a scenario, write metrics, series and plots."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from controller.errors import ConfigError
from drift_testbed import scenario as scenario_mod
from drift_testbed.progress import Progress


def register(sub) -> None:
    p = sub.add_parser("run", help="run a scenario (built-in name or .toml path)")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: runs/<scenario>)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scenario field, e.g. nmpc.horizon_steps=80 (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--record", type=Path, default=None, metavar="FILE.rrd",
                   help="write a Rerun recording (headless)")
    p.add_argument("--spawn", action="store_true", help="open a Rerun viewer and stream to it")
    p.add_argument("--connect", default=None, metavar="URL",
                   help="stream to a running Rerun viewer")
    p.set_defaults(func=main)


def main(args) -> int:
    sc = scenario_mod.load(args.scenario, args.set)
    out = args.out or Path("runs") / sc.name
    out.mkdir(parents=True, exist_ok=True)
    progress = Progress(f"run {sc.name}", enabled=not args.quiet)
    if sc.kind == "convergence":
        return _run_convergence(sc, out, progress)
    from drift_testbed.drift_run import run_drift_scenario

    return run_drift_scenario(sc, out, progress, observer=_observer(args))


def _observer(args):
    if not (args.record or args.spawn or args.connect):
        return None
    try:
        from drift_testbed.rerun_log import make_observer

        return make_observer(record=args.record, spawn=args.spawn, connect=args.connect)
    except (ConfigError, ImportError) as exc:
        print(f"drift-testbed run: warning: Rerun logging disabled: {exc}", file=sys.stderr)
        return None


def _run_convergence(sc, out: Path, progress) -> int:
    from controller.equilibrium import drift_equilibrium
    from drift_testbed.convergence import convergence_metrics, run_convergence
    from drift_testbed.outputs import write_convergence_outputs

    runs: list = []
    t0 = time.perf_counter()
    try:
        metrics = run_convergence(sc, runs, progress)
    except KeyboardInterrupt:
        eq = drift_equilibrium(sc.convergence.speed_ref_mps, sc.convergence.sideslip_ref_rad,
                               sc.vehicle)
        metrics = convergence_metrics(sc, runs, eq, time.perf_counter() - t0)
        metrics["interrupted"] = True
        write_convergence_outputs(out, sc, runs, metrics)
        print(f"interrupted: kept {len(runs)} finished run(s) in {out}", file=sys.stderr)
        return 130
    progress.done()
    write_convergence_outputs(out, sc, runs, metrics)
    for r in metrics["runs"]:
        ttc = r["time_to_converge_s"]
        state = f"converged at {ttc:.2f} s" if r["converged"] else (
            f"NOT converged ({r['error'] or 'outside tolerance at the end'})")
        print(f"{r['name']:28s} {state}")
    print(f"wrote {out}/metrics.json, timeseries.csv, convergence.png")
    return 0
