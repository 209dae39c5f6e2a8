"""`drift-testbed population SCENARIO --drivers 100 --seed 1 --out DIR`: simulated drivers.

A seeded population of imperfect drivers (reaction delay, steering noise and
bandwidth, timing and size of the sideslip requests, early or late full throttle,
lifting mid-drift, the occasional wrong-way steer) runs the scenario's timeline
twice each, with the scenario's controller and without assistance, as sweep runs
(local workers or --scheduler for Dask). DIR/summary.json has the success rates
with Wilson 95 % intervals, the failure modes and success by behaviour; DIR has
the plots, results.csv (one row per driver) and runs/<id>/. Running the same
command again resumes; docs/population.md defines success and every distribution.
"""

from __future__ import annotations

import dataclasses
import sys

from controller.errors import ConfigError
from drift_testbed import scenario as scenario_mod
from drift_testbed.commands import args as options
from drift_testbed.config import build, parse_override
from drift_testbed.drivers.population import DriverModel
from drift_testbed.experiments.population import MAX_DRIVERS, run_population
from drift_testbed.progress import Progress
from drift_testbed.scenario import MAX_SEED


def register(sub) -> None:
    p = options.add_command(
        sub, "population", "a population of simulated drivers, assisted and unassisted: "
                           "success rates with confidence intervals",
        options.docstring_body(__doc__))
    p.add_argument("scenario", metavar="SCENARIO",
                   help="built-in name or .toml path (kind drift, with its driver timeline)")
    p.add_argument("--drivers", type=options.integer(1, MAX_DRIVERS), default=100, metavar="N",
                   help=f"number of simulated drivers (default 100, at most {MAX_DRIVERS})")
    p.add_argument("--seed", type=options.integer(0, MAX_SEED), default=0, metavar="S",
                   help="population seed (default 0): driver i draws from (S, i)")
    options.add_scenario_arguments(p, "population")
    p.add_argument("--driver-model", action="append", default=[], metavar="FIELD=VALUE",
                   help="change one distribution of the driver model, e.g. "
                        "wrong_way_probability=0.3 (repeatable; docs/population.md)")
    options.add_workers_arguments(p)
    p.add_argument("--no-plots", action="store_true", help="skip the population's figures")
    options.add_quiet_argument(p)
    p.set_defaults(func=main)


def driver_model(assignments: list[str]):
    """DriverModel with FIELD=VALUE changes, each checked (one line naming the field)."""
    values = {}
    for text in assignments:
        keys, value = parse_override(text, "--driver-model", "FIELD=VALUE")
        if len(keys) != 1:
            raise ConfigError(f"--driver-model {text!r}: expected FIELD=VALUE (fields: "
                              f"{', '.join(f.name for f in dataclasses.fields(DriverModel))})")
        if keys[0] in values:
            raise ConfigError(f"--driver-model {keys[0]}: given more than once")
        values[keys[0]] = value
    return build(DriverModel, values, "--driver-model", sep=" ")


def main(args) -> int:
    options.check_workers(args)
    model = driver_model(args.driver_model)
    path = scenario_mod.resolve(args.scenario)
    out = options.scenario_output_folder(args, "population", path.stem)
    progress = Progress(f"population {path.stem}", enabled=not args.quiet, step=0.02)
    res = run_population(path, out, drivers=args.drivers, seed=args.seed, model=model,
                         base_overrides=args.set, plant=args.plant, workers=args.workers,
                         scheduler=args.scheduler, plots=not args.no_plots,
                         progress=progress)
    s = res.summary
    if res.interrupted:
        return options.report_interrupted(out, s["drivers_finished"], s["drivers_planned"],
                                          "drivers")
    progress.done()
    damaged = f", {len(res.rerun_damaged)} rerun: damaged" if res.rerun_damaged else ""
    print(f"{s['drivers_finished']}/{s['drivers_planned']} drivers ({res.reused} runs "
          f"reused{damaged})")
    for arm in ("assisted", "unassisted"):
        rate, ci = s[f"{arm}_success_rate"], s[f"{arm}_success_ci95"]
        text = "-" if rate is None else (f"{100 * rate:.1f} % (95 % CI {100 * ci[0]:.1f}-"
                                         f"{100 * ci[1]:.1f} %)")
        print(f"  {arm:10s} success {s[f'{arm}_successes']}/{s['drivers_finished']} = {text}")
        for reason, count in s["failed_criteria"][arm].items():
            print(f"      {count:4d} x {reason}")
    plots = "" if args.no_plots else " plots and"
    print(f"wrote {out}/summary.json, results.csv, drivers.csv,{plots} runs/<id>/")
    if options.report_lost_runs("population", res.lost):
        return 1
    if res.rows and s["errored_runs"] == 2 * len(res.rows):
        print("drift-testbed population: every run errored (see runs/<id>/run.json)",
              file=sys.stderr)
        return 1
    return 0
