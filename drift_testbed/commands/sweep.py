"""`drift-testbed sweep SCENARIO --vary KEY=VALUES ... --out DIR`: robustness sweeps.

Grid:        --vary plant.friction_scale=0.6:1.1:6 --vary mass=0.9,1.0,1.2
Monte-Carlo: --samples 50 --seed 1 --vary friction=0.7..1.1 --vary all
Cluster:     --scheduler tcp://HOST:PORT (Dask distributed, extra [cluster])

See drift_testbed.sweep for the success definition and docs/robustness.md.
"""

from __future__ import annotations

import sys

from controller.errors import ConfigError
from drift_testbed import scenario as scenario_mod
from drift_testbed.commands import args as options
from drift_testbed.plants import perturbations
from drift_testbed.progress import Progress
from drift_testbed.scenario import MAX_SEED
from drift_testbed.sweep import parse_vary, run_sweep
from drift_testbed.sweep.plan import MAX_RUNS


def register(sub) -> None:
    names = ", ".join(perturbations.PERTURBATIONS)
    p = options.add_command(
        sub, "sweep", "robustness sweep: many runs with perturbed plants (grid or Monte-Carlo)",
        options.docstring_body(__doc__).rsplit("\n\n", 1)[0]
        + f"\n\nperturbation names: {names}\n(or any dotted scenario key, e.g. "
        "plant.friction_scale, nmpc.horizon_steps)")
    p.add_argument("scenario", metavar="SCENARIO", help="built-in name or .toml path (kind drift)")
    p.add_argument("--vary", action="append", default=[], metavar="KEY=VALUES",
                   help="start:stop:count, v1,v2,..., lo..hi (Monte-Carlo), a bare "
                        "perturbation name (its default range) or 'all' (repeatable)")
    p.add_argument("--samples", type=options.integer(1, MAX_RUNS), default=None, metavar="N",
                   help="Monte-Carlo: N seeded draws instead of a grid")
    p.add_argument("--seed", type=options.integer(0, MAX_SEED), default=None, metavar="S",
                   help="Monte-Carlo base seed (default 0); grid: the seed of every run "
                        "(default: the scenario's)")
    options.add_scenario_arguments(p, "sweep")
    options.add_workers_arguments(p)
    # each run's figures cost about as much as a short run (docs/performance.md): on request
    plots = p.add_mutually_exclusive_group()
    plots.add_argument("--plots", action="store_true",
                       help="also draw each run's figures (the sweep's own plots are always "
                            "drawn)")
    plots.add_argument("--no-plots", action="store_true",
                       help="no figures for the runs (the default; kept for old commands)")
    p.add_argument("--oracle", action="store_true",
                   help="run each failed draw again with the controller's model told the "
                        "truth about its perturbations; class the failures as model "
                        "mismatch or structural (summary.json 'attribution')")
    p.add_argument("--record-failures", action="store_true",
                   help="write a Rerun recording (failure.rrd) for each failed run")
    options.add_quiet_argument(p)
    p.set_defaults(func=main)


def main(args) -> int:
    options.check_workers(args)
    if not args.vary:
        raise ConfigError("give at least one --vary KEY=VALUES")
    path = scenario_mod.resolve(args.scenario)
    varies = [parse_vary(v) for v in args.vary]
    out = options.scenario_output_folder(args, "sweep", path.stem)
    progress = Progress(f"sweep {path.stem}", enabled=not args.quiet, step=0.02)
    res = run_sweep(path, varies, out, base_overrides=args.set, samples=args.samples,
                    seed=args.seed, workers=args.workers, scheduler=args.scheduler,
                    plots=args.plots, record_failures=args.record_failures,
                    plant=args.plant, oracle=args.oracle, progress=progress)
    s = res.summary
    if res.interrupted:
        return options.report_interrupted(out, s["runs_finished"], s["runs_planned"], "runs")
    progress.done()
    rate = s["success_rate"]
    damaged = f", {len(res.rerun_damaged)} rerun: damaged" if res.rerun_damaged else ""
    print(f"{s['runs_finished']}/{s['runs_planned']} runs ({res.skipped} reused{damaged}), success "
          f"{s['successes']}/{s['runs_finished']}"
          + (f" = {100 * rate:.0f} %" if rate is not None else ""))
    for reason, count in s["failed_criteria"].items():
        print(f"  {count:4d} x {reason}")
    if "attribution" in s:
        a = s["attribution"]
        print(f"  failures: {a['mismatch']} model mismatch (the oracle passes), "
              f"{a['structural']} structural (the oracle fails too), "
              f"{a['unattributed']} without a model counterpart")
    print(f"wrote {out}/results.csv, summary.json, plots and runs/<id>/")
    if options.report_lost_runs("sweep", res.lost):
        return 1
    errored = [r for r in res.rows if r.get("error")]
    if res.rows and len(errored) == len(res.rows):
        # every run failed to run at all: that is not a robustness result
        print(f"drift-testbed sweep: every run errored, first: {errored[0]['error']}",
              file=sys.stderr)
        return 1
    return 0
