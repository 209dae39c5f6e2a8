"""`drift-testbed matrix --out DIR`: every drift scenario on every registered plant, each
judged by its task's verdict (drift_testbed.experiments.matrix); writes matrix.md / .csv /
.json and each run's files under DIR/<scenario>/<plant>/."""

from __future__ import annotations

import sys

from drift_testbed.commands import args as options
from drift_testbed.experiments.matrix import DEFAULT_SCENARIOS, markdown_table, run_matrix
from drift_testbed.plants import plant_names
from drift_testbed.progress import Progress


def register(sub) -> None:
    p = sub.add_parser("matrix", help="the cross-plant table: scenarios x plants, pass/fail")
    p.add_argument("--scenarios", default=None, metavar="A,B,...",
                   help="scenarios (default: the paper-drift family, the road changes, the "
                        "drift transition and the two quiet ones)")
    p.add_argument("--plants", default=None, metavar="A,B,...",
                   help="registered plants (default: all)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override for every run (controller settings, not [plant] fields "
                        "that only some plants have)")
    options.add_workers_arguments(p, default=2, scheduler=False)
    p.add_argument("--out", type=options.path, required=True, help="output folder")
    p.add_argument("--plots", action="store_true",
                   help="also draw each cell's run figures (time history, phase planes)")
    options.add_quiet_argument(p)
    p.set_defaults(func=main)


def main(args) -> int:
    scenarios = options.name_list(args.scenarios, list(DEFAULT_SCENARIOS), "--scenarios")
    plants = options.name_list(args.plants, plant_names(), "--plants")
    out = options.output_folder(args.out)
    progress = Progress("matrix", enabled=not args.quiet, step=0.05)
    cells = run_matrix(scenarios, plants, out, overrides=args.set, workers=args.workers,
                       plots=args.plots, progress=progress)
    progress.done()
    print(markdown_table(cells))
    print(f"{sum(c.passed for c in cells)}/{len(cells)} cells pass; wrote {out}/matrix.md")
    # a cell that errored is a missing measurement, not a failed drift: the table is
    # incomplete, so the command fails (a failed cell is a result: exit 0)
    errored = [c for c in cells if c.error]
    for c in errored:
        print(f"drift-testbed matrix: {c.scenario} on {c.plant} errored: {c.error}",
              file=sys.stderr)
    return 1 if errored else 0
