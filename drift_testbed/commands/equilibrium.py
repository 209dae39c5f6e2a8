"""`drift-testbed equilibrium --speed V --sideslip BETA [--json]`: all drift equilibria."""

from __future__ import annotations

import dataclasses
import json

from controller.equilibrium import EquilibriumSolver
from controller.errors import ConfigError
from drift_testbed.commands import model_choice
from drift_testbed.commands.args import number
from drift_testbed.config import apply_overrides
from drift_testbed.scenario import MAX_SPEED_MPS


def register(sub) -> None:
    p = sub.add_parser("equilibrium", help="steady states of the single-track model at V, beta")
    p.add_argument("--speed", type=number(1.0, MAX_SPEED_MPS, "m/s", low_open=True),
                   required=True, help="speed V [m/s], in (1, 100]")
    p.add_argument("--sideslip", type=number(-1.5, 1.5, "rad"), required=True,
                   help="sideslip beta [rad], in [-1.5, 1.5] (the model ends at pi/2)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    model_choice.add_argument(p)
    p.add_argument("--set", action="append", default=[], metavar="vehicle.KEY=VALUE",
                   help="override a vehicle parameter, e.g. vehicle.friction_coefficient=0.8")
    p.set_defaults(func=main)


def main(args) -> int:
    data = apply_overrides({"vehicle": {}}, args.set)
    if set(data) != {"vehicle"}:
        raise ConfigError("--set: only vehicle.KEY=VALUE is accepted here")
    vehicle = model_choice.controller_vehicle(args.controller, data["vehicle"])
    model = model_choice.describe(args.controller, vehicle)
    eqs = EquilibriumSolver(vehicle).solve(args.speed, args.sideslip)
    if not eqs:
        raise ConfigError(f"no equilibrium at V = {args.speed} m/s, beta = {args.sideslip} rad "
                          f"({model})")
    if args.json:
        print(json.dumps({"model": {"controller": args.controller,
                                    "vehicle": dataclasses.asdict(vehicle)},
                          "equilibria": [e.to_json() for e in eqs]}, indent=2))
        return 0
    print(f"Equilibria of the single-track model at V = {args.speed} m/s, "
          f"beta = {args.sideslip} rad")
    print(model)
    head = (f"{'r [rad/s]':>10} {'delta [rad]':>12} {'delta_w [rad]':>14} {'tau [%]':>9} "
            f"{'F_xr [N]':>9}  {'type':8} eigenvalues")
    print(head)
    for e in eqs:
        eig = ", ".join(f"{z.real:.3g}{z.imag:+.3g}j" if z.imag else f"{z.real:.3g}"
                        for z in e.eigenvalues)
        print(f"{e.yaw_rate_radps:10.4f} {e.road_wheel_angle_rad:12.4f} {e.steer_wheel_rad:14.3f} "
              f"{e.throttle_pct:9.2f} {e.rear_force_n:9.1f}  {e.kind:8} {eig}")
    return 0
