"""`drift-testbed plant-check [--plant NAME ...] [--json] [--out DIR]`: characterise plants
open loop, the same way for each (drift_testbed.characterise)."""

from __future__ import annotations

import json
import math
import sys

from controller.errors import ConfigError
from drift_testbed.characterise.report import STIFFNESS_SPEEDS_MPS, run_plant_check
from drift_testbed.commands.args import output_folder
from drift_testbed.commands.args import path as args_path
from drift_testbed.outputs import _clean


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "plant-check",
        help="tyre curves, cornering stiffness, launch, max lateral acceleration and power "
             "oversteer of one or more plants (JSON under plants.NAME, overlay PNG)",
    )
    p.add_argument("--plant", action="append", default=None, metavar="NAME[:FIELD=VALUE,...]",
                   help="registered plant, optionally with parameter overrides, e.g. "
                        "mujoco:tyre=legacy; repeatable (default: mujoco)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="plant parameter override for every --plant, repeatable")
    p.add_argument("--speeds", default=None, metavar="V1,V2,...",
                   help="speeds (m/s) of the cornering-stiffness sweeps (default 8,10,20,25,30;"
                        " each in 2-80 m/s; 20 m/s is always measured: the peaks come from "
                        "it)")
    p.add_argument("--json", action="store_true", help="print the JSON report")
    p.add_argument("--out", type=args_path, default=None,
                   help="folder for plant_check.json and tyre_curves.png")
    p.set_defaults(func=run)


def _table(report: dict) -> str:
    lines = []
    for label, s in report["plants"].items():
        lines.append(f"{label} ({s['label']})")
        for key, value in s.items():
            if key in ("plant", "label"):
                continue
            if isinstance(value, dict):
                value = ", ".join(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}"
                                  for k, v in value.items())
            elif isinstance(value, float):
                value = f"{value:.4g}"
            lines.append(f"  {key:36s} {value}")
    return "\n".join(lines)


# the cornering test needs a moving car (the model is singular near standstill) and a
# road car's speeds
_SPEED_RANGE_MPS = (2.0, 80.0)


def _speeds(text: str) -> tuple[float, ...]:
    lo, hi = _SPEED_RANGE_MPS
    try:
        speeds = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--speeds {text!r}: expected numbers separated by commas"
                          ) from None
    bad = [v for v in speeds if not (math.isfinite(v) and lo <= v <= hi)]
    if bad:
        raise ConfigError(f"--speeds {text!r}: each speed must be in [{lo:g}, {hi:g}] m/s, "
                          f"got {bad[0]:g}")
    return speeds


def run(args) -> int:
    speeds = STIFFNESS_SPEEDS_MPS
    if args.speeds is not None:
        speeds = _speeds(args.speeds)
    if args.out is not None:
        output_folder(args.out)
    report = run_plant_check(args.plant or ["mujoco"], args.set, args.out, speeds=speeds,
                             progress=lambda m: print(m, file=sys.stderr, flush=True))
    if args.json:
        print(json.dumps(_clean(report), indent=2, allow_nan=False))
    else:
        print(_table(report))
    if args.out is not None:
        print(f"wrote {args.out}/plant_check.json and tyre_curves.png", file=sys.stderr)
    return 0
