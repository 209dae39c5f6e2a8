"""Tiny positive settings: a field that must be > 0 and that the code divides by has a
lower bound with its reason, refused at load in one line; every other positive-only
field takes the smallest positive float without an internal error or a hang.

The list below was found systematically: every float field of every section a scenario
has, at 1e-300 and 5e-324, run for three samples on each plant (and a grep for divisions
by settings); each was a ZeroDivisionError, a singular matrix, an overflow or a hang."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import typing
from pathlib import Path

import pytest

from controller.errors import ConfigError
from controller.friction import FrictionEstimatorSettings
from controller.nmpc import NmpcSettings
from controller.supervisor import SupervisorSettings
from controller.vehicle import VehicleParams
from drift_testbed import cli
from drift_testbed.plants import get_plant_spec
from drift_testbed.scenario import load

SHORT = Path(__file__).parent / "data" / "short-drift.toml"
DIVISORS = [
    "vehicle.cog_to_front_axle_m", "vehicle.cog_to_rear_axle_m",
    "vehicle.friction_coefficient", "vehicle.gravity_mps2", "vehicle.steering_ratio",
    "vehicle.sliding_slip_width", "vehicle.motor.wheel_radius_m",
    "nmpc.max_speed_mps", "nmpc.max_sideslip_rad", "nmpc.max_steer_rate_radps",
    "nmpc.max_throttle_rate_pctps", "nmpc.front_slip_scale_rad",
    "nmpc.max_sideslip_rate_radps", "nmpc.yaw_rate_scale_radps",
    "estimator.error_speed_mps", "estimator.error_sideslip_rad",
    "estimator.error_yaw_rate_radps",
    "plant.friction_scale", "plant.front_friction_scale", "plant.rear_friction_scale",
]


@pytest.mark.parametrize("value", ["1e-300", "5e-324"])
@pytest.mark.parametrize("key", DIVISORS)
def test_a_tiny_divisor_is_refused_with_its_bound(key, value):
    with pytest.raises(ConfigError) as err:
        load(str(SHORT), [f"{key}={value}"], plant="single-track")
    text = str(err.value)
    field = key.split(".")[-1]
    assert f"{field}: must be in [" in text and "(" in text.split("must be in", 1)[1], text


@pytest.mark.parametrize("plant", ["single-track", "double-track", "commonroad"])
@pytest.mark.parametrize("value", ["1e-300", "5e-324"])
def test_a_tiny_plant_step_is_refused_not_run_for_ever(plant, value):
    with pytest.raises(ConfigError, match="plant.timestep_s: .* plant steps per controller "
                                          "sample .*: the run would not end|timestep_s: must"):
        load(str(SHORT), [f"plant.timestep_s={value}"], plant=plant)


def test_a_friction_step_cannot_take_the_friction_below_the_bound():
    with pytest.raises(ConfigError, match="friction_scale x friction_step_scale must be >="):
        load(str(SHORT), ["plant.friction_scale=0.1", "plant.friction_step_time_s=1.0",
                          "plant.friction_step_scale=0.1"], plant="single-track")


def _float_fields(cls, prefix: str) -> list[str]:
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if kind is float:
            out.append(f"{prefix}.{f.name}")
        elif dataclasses.is_dataclass(kind):
            out += _float_fields(kind, f"{prefix}.{f.name}")
    return out


def _accepted(key: str, value: str) -> bool:
    try:
        load(str(SHORT), [f"{key}={value}"], plant="single-track")
    except ConfigError:
        return False
    return True


def _positive_only_fields() -> list[str]:
    """Every float field of the single-track scenario that refuses 0 and takes 5e-324."""
    sections = {"vehicle": VehicleParams, "nmpc": NmpcSettings,
                "supervisor": SupervisorSettings, "estimator": FrictionEstimatorSettings,
                "plant": get_plant_spec("single-track").params_class}
    keys = [k for name, cls in sections.items() for k in _float_fields(cls, name)]
    return [k for k in keys if _accepted(k, "5e-324") and not _accepted(k, "0.0")]


def test_the_list_of_positive_only_fields_is_not_empty():
    # the systematic test below needs fields to work on (an empty list passes vacuously)
    assert "nmpc.weight_speed" in _positive_only_fields()


# one case per field: the workers share them (about 2 s each)
@pytest.mark.parametrize("key", _positive_only_fields())
def test_every_positive_only_field_takes_the_smallest_float_without_an_internal_error(
        tmp_path, key):
    err = io.StringIO()
    # the estimator on, so its settings are used; the NMPC interpreted (no C build); no
    # figures (three samples: a time history of nothing, ~0.8 of the case's ~0.9 CPU s)
    args = ["run", str(SHORT), "--plant", "single-track", "--quiet", "--no-plots", "--out",
            str(tmp_path / key), "--set", f"{key}=5e-324", "--set", "duration_s=0.03",
            "--set", "nmpc.jit=false", "--set", "estimator.friction_adaptation=true"]
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(args)
    assert code in (0, 3, 4) and "internal error" not in err.getvalue(), (
        f"{key}: exit {code}: {err.getvalue().strip()[-200:]}")


def test_every_built_in_plant_refuses_a_tiny_friction_scale():
    for plant in ("single-track", "double-track", "commonroad", "mujoco"):
        with pytest.raises(ConfigError, match="friction_scale: must be in \\[0.05"):
            load(str(SHORT), ["plant.friction_scale=1e-300"], plant=plant)
