"""`drift-testbed model-info [--json]`: whole-vehicle numbers of a compiled MuJoCo car."""

from __future__ import annotations

import dataclasses
import json

from controller.errors import ConfigError
from drift_testbed.mujoco_params import MujocoPlantParams


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "model-info", help="mass, inertia, CoG, static axle loads measured on a MuJoCo model"
    )
    p.add_argument("--model", default="rwd_car", help="MJCF model folder name")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="MujocoPlantParams override, repeatable (e.g. mass_scale=1.1)",
    )
    p.set_defaults(func=run)


def parse_overrides(items: list[str]) -> MujocoPlantParams:
    fields = {f.name: f for f in dataclasses.fields(MujocoPlantParams)}
    values = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or key not in fields:
            raise ConfigError(
                f"--set {item!r}: expected FIELD=VALUE with FIELD in {', '.join(sorted(fields))}"
            )
        try:
            values[key] = int(text) if key == "seed" else float(text)
        except ValueError:
            raise ConfigError(f"--set {item!r}: {text!r} is not a number") from None
    return MujocoPlantParams(**values)


def run(args) -> int:
    from drift_testbed.characterise import model_info
    from drift_testbed.mujoco_plant import MujocoPlant

    info = model_info(MujocoPlant(args.model, parse_overrides(args.set)))
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        for key, value in info.items():
            print(f"{key:26s} {value:.6g}" if isinstance(value, float) else f"{key:26s} {value}")
    return 0
