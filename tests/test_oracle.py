"""Mismatch attribution (`sweep --oracle`): which perturbations the model can be told, and
how a failed draw is classed from its oracle run."""

from __future__ import annotations

import json

import pytest

from controller.vehicle import VehicleParams
from drift_testbed import cli
from drift_testbed.plants import perturbations
from drift_testbed.plants.registry import get_plant_spec
from drift_testbed.sweep import oracle
from drift_testbed.sweep.plan import RunPlan


def test_the_model_is_told_what_it_can_represent_in_the_plants_order():
    told = perturbations.oracle_overrides(
        {"friction": 0.8, "mass": 1.1, "yaw_inertia": 0.9, "cog_shift_m": 0.05,
         "motor_torque": 0.9, "payload_kg": 0.0, "latency_s": 0.01, "rear_friction": 0.9},
        get_plant_spec("mujoco"), VehicleParams())
    fields = dict(t.split("=", 1) for t in told)
    assert float(fields["vehicle.friction_coefficient"]) == pytest.approx(0.8)
    # yaw_inertia scales the inertia mass already scaled (x 1.1 x 0.9); payload 0 then x 1
    assert float(fields["vehicle.yaw_inertia_kgm2"]) == pytest.approx(1287.0 * 1.1 * 0.9)
    assert float(fields["vehicle.mass_kg"]) == pytest.approx(1937.0 * 1.1)
    assert float(fields["vehicle.cog_to_front_axle_m"]) == pytest.approx(1.347 - 0.05)
    assert float(fields["vehicle.motor.peak_torque_nm"]) == pytest.approx(360.0)
    # nothing else: the model has one mu (rear_friction), and no sensor or latency
    assert set(fields) == {f"vehicle.{k}" for k in (
        "friction_coefficient", "mass_kg", "yaw_inertia_kgm2", "cog_to_front_axle_m",
        "cog_to_rear_axle_m", "motor.peak_torque_nm", "motor.peak_power_w")}


def test_a_model_without_load_transfer_is_not_given_a_height():
    spec = get_plant_spec("mujoco")
    assert perturbations.oracle_overrides({"cog_height_m": 0.6}, spec, VehicleParams()) == [
        "vehicle.cog_height_m=0.6"]
    flat = VehicleParams(cog_height_m=0.0)
    assert perturbations.oracle_overrides({"cog_height_m": 0.6}, spec, flat) == []


def test_a_dotted_plant_key_is_its_perturbation():
    told = perturbations.oracle_overrides({"plant.friction_scale": 0.7},
                                          get_plant_spec("double-track"), VehicleParams())
    assert told == ["vehicle.friction_coefficient=0.7"]


def test_a_plant_built_from_the_model_keeps_its_car_when_the_model_is_told():
    # the single-track plant integrates [vehicle] x its perturbations: told mu 0.7, the
    # model carries the 0.7 and the plant's own factor returns to 1 (the same road)
    told = perturbations.oracle_overrides({"friction": 0.7, "latency_s": 0.01},
                                          get_plant_spec("single-track"), VehicleParams())
    assert told == ["vehicle.friction_coefficient=0.7", "plant.friction_scale=1.0"]


def test_failures_are_classed_by_their_oracle():
    plans = [RunPlan(i, f"r{i}", 0, {"friction": 0.7}, ()) for i in range(4)]
    rows = [{"run_id": "r0", "success": True}, {"run_id": "r1", "success": False},
            {"run_id": "r2", "success": False}, {"run_id": "r3", "success": False}]
    told = [RunPlan(1, "o1", 0, {}, ()), RunPlan(2, "o2", 0, {}, ())]
    oracle.attribute(rows, plans, told, [{"run_id": "o1", "success": True},
                                         {"run_id": "o2", "success": False}])
    assert [r["failure_class"] for r in rows] == ["", "mismatch", "structural",
                                                   "unattributed"]
    s = oracle.summary(rows)
    assert (s["failures"], s["mismatch"], s["structural"], s["unattributed"]) == (3, 1, 1, 1)
    assert s["oracle_success_rate"] == pytest.approx(0.5)


@pytest.mark.slow
def test_sweep_oracle_classes_a_friction_mismatch(tmp_path, capsys):
    """On the single-track plant the model is the plant: paper-drift on a wet road (mu x 0.6)
    the controller is not told about is pure mismatch (measured: the initiation overshoots
    by 0.135 rad, before the friction estimate can know the road; hold 0.007 rad), and told
    the truth the same draw passes (overshoot 0)."""
    out = tmp_path / "sw"
    args = ["sweep", "paper-drift", "--plant", "single-track", "--vary", "friction=0.6",
            "--oracle", "--no-plots", "--quiet", "--out", str(out), "--workers", "1"]
    assert cli.main(args) == 0
    s = json.loads((out / "summary.json").read_text())
    a = s["attribution"]
    assert s["successes"] == 0 and a["failures"] == 1, s["failed_criteria"]
    assert a["mismatch"] == 1 and a["structural"] == 0
    assert "1 model mismatch" in capsys.readouterr().out
