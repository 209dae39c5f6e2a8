"""`drift-testbed score --controller NAME --out DIR`: the standard suite for a controller.

The matrix (drift, road-change, transition and quiet scenarios) on every plant, paper-drift
on a road of mu x 0.5, a friction x mass envelope, a Monte-Carlo over every perturbation a
plant supports, a population of simulated drivers and the controller's compute time, each
run judged by its scenario's one verdict (docs/verdict.md). Writes DIR/scorecard.json,
scorecard.md and scorecard.png; runs/<id>/ keeps every run's metrics, so running the same
command again resumes. --quick: one of each kind of study (a few minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from drift_testbed.commands.args import (
    add_workers_arguments,
    check_workers,
    integer,
    name_list,
    output_folder,
    report_lost_runs,
)
from drift_testbed.commands.args import path as args_path
from drift_testbed.experiments.scorecard import FULL, QUICK, markdown, run_score
from drift_testbed.plants import plant_names
from drift_testbed.progress import Progress


def register(sub) -> None:
    p = sub.add_parser(
        "score", help="the standard suite for a controller: verdict counts per plant",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=__doc__.split("\n\n", 1)[1])
    p.add_argument("--controller", default="assisted", metavar="NAME",
                   help="a registered controller (drift-testbed list --controllers; "
                        "default assisted)")
    p.add_argument("--plants", default=None, metavar="A,B,...",
                   help="registered plants (default: all)")
    p.add_argument("--quick", action="store_true", help="the reduced suite")
    p.add_argument("--samples", type=integer(0, 10_000), default=None, metavar="N",
                   help="Monte-Carlo draws per plant (default: the suite's, 60 / quick 3)")
    p.add_argument("--drivers", type=integer(0, 5_000), default=None, metavar="N",
                   help="simulated drivers (default: the suite's, 100 / quick 3)")
    p.add_argument("--oracle", action="store_true",
                   help="class the Monte-Carlo failures as model mismatch or structural "
                        "(runs each failed draw again with the model told the truth)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override for every run (controller settings, repeatable)")
    p.add_argument("--out", type=args_path, default=None,
                   help="output folder (default: runs/score-<controller>[-quick])")
    add_workers_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=main)


def main(args) -> int:
    check_workers(args)
    plants = name_list(args.plants, plant_names(), "--plants")
    suite = QUICK if args.quick else FULL
    if args.samples is not None:
        suite = dataclasses.replace(suite, monte_carlo_samples=args.samples)
    if args.drivers is not None:
        suite = dataclasses.replace(suite, population_drivers=args.drivers)
    default = f"score-{args.controller}" + ("-quick" if args.quick else "")
    out = output_folder(args.out or Path("runs") / default)
    progress = Progress(f"score {args.controller}", enabled=not args.quiet, step=0.02)
    card = run_score(args.controller, plants, out, suite=suite, base_overrides=args.set,
                     oracle=args.oracle, workers=args.workers, scheduler=args.scheduler,
                     progress=progress)
    if card["interrupted"]:
        print(f"interrupted: what finished is kept in {out}; run the same command again to "
              "continue", file=sys.stderr)
        return 130
    progress.done()
    print(markdown(card))
    runs = card["runs"]
    print(f"{runs['planned']} runs ({runs['reused']} reused)")
    print(f"wrote {out}/scorecard.json, scorecard.md, scorecard.png and runs/<id>/")
    return 1 if report_lost_runs("score", card["lost_runs"]) else 0
