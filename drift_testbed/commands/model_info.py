"""`drift-testbed model-info [--json]`: whole-vehicle numbers of a compiled MuJoCo car."""

from __future__ import annotations

import json

from controller.errors import ConfigError
from drift_testbed.config import build, parse_override
from drift_testbed.plants.mujoco.characterise import model_info
from drift_testbed.plants.mujoco.params import MujocoPlantParams
from drift_testbed.plants.mujoco.plant import MujocoPlant


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "model-info", help="mass, inertia, CoG, static axle loads measured on a MuJoCo model"
    )
    p.add_argument("--model", default=None, help="built-in MJCF car (default rwd_car)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="MujocoPlantParams override, repeatable (e.g. mass_scale=1.1)",
    )
    p.set_defaults(func=run)


def parse_overrides(items: list[str], model: str | None = None) -> MujocoPlantParams:
    """`--set FIELD=VALUE` items as MujocoPlantParams, through the scenario parser
    (drift_testbed.config), so types and unknown fields are checked the same way."""
    values = {}
    for item in items:
        keys, value = parse_override(item, "--set", "FIELD=VALUE")
        if len(keys) != 1:
            raise ConfigError(f"--set {item!r}: expected FIELD=VALUE (no section)")
        values[keys[0]] = value
    if model is not None:
        try:
            build(MujocoPlantParams, {"model": model}, "--model", sep=" ")
        except ConfigError as exc:
            raise ConfigError(str(exc).replace("--model model:", "--model:")) from None
        values["model"] = model
    return build(MujocoPlantParams, values, "--set")


def run(args) -> int:
    info = model_info(MujocoPlant(parse_overrides(args.set, args.model)))
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        for key, value in info.items():
            print(f"{key:26s} {value:.6g}" if isinstance(value, float) else f"{key:26s} {value}")
    return 0
