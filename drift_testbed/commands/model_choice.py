"""Which single-track model a model-only command (equilibrium, phase-plane) uses: a
registered controller's configuration (its [vehicle] defaults, under --set), named in the
command's output, so that a portrait of the default configuration's model (sliding tyre,
rear load transfer) is not taken for the paper's equations."""

from __future__ import annotations

from controller.errors import ConfigError
from controller.vehicle import VehicleParams
from drift_testbed.config import build
from drift_testbed.controllers.registry import DEFAULT_CONTROLLER, get_controller_spec

__all__ = ["DEFAULT_CONTROLLER", "add_argument", "controller_vehicle", "describe"]


def add_argument(parser, default: str | None = DEFAULT_CONTROLLER, also: str = "") -> None:
    parser.add_argument("--controller", default=default, metavar="NAME",
                        help="whose model: a registered controller's configuration "
                             f"(default {also or DEFAULT_CONTROLLER}; 'paper': the paper's "
                             "eq. (1)-(2))")


def controller_vehicle(controller: str, vehicle: dict) -> VehicleParams:
    """The controller's VehicleParams with the given [vehicle] fields on top."""
    try:
        spec = get_controller_spec(controller)
    except ConfigError as exc:
        raise ConfigError(f"--controller: {exc}") from None
    return build(VehicleParams, {**spec.settings_defaults.get("vehicle", {}), **vehicle},
                 "vehicle")


def describe(controller: str, vp: VehicleParams) -> str:
    """One line: whose model, and how its tyre and axle loads differ from the paper's."""
    tyre = ("Fiala's tyre, eq. (2)" if vp.sliding_friction_ratio == 1.0 else
            f"Fiala's tyre sliding to {vp.sliding_friction_ratio:g} mu beyond its peak")
    loads = ("static axle loads" if vp.cog_height_m == 0 else
             f"rear axle load transfer (CoG height {vp.cog_height_m:g} m)")
    return (f"model: the single-track model of controller {controller!r}: {tyre}, {loads}, "
            f"mu {vp.friction_coefficient:g}")
