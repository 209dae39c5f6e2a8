"""The generic characterisation (drift_testbed.characterise) on the single-track plant, whose
tyres are known exactly (Fiala, Table I), the plant-check command, and the hold yaw-rate
roughness metric."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from controller.errors import ConfigError
from controller.vehicle import VehicleParams
from drift_testbed.characterise.report import characterise, parse_plant
from drift_testbed.characterise.tyres import fiala_force, fit_cornering_stiffness
from drift_testbed.cli import main
from drift_testbed.tasks.metrics import yaw_rate_roughness

# one xdist worker for the module: its module-scoped fixtures (the plant characterisation) are
# built once, not once per worker
pytestmark = pytest.mark.xdist_group("characterise")

TABLE_I = VehicleParams()
FIELDS = ["cornering_stiffness_front_npr", "cornering_stiffness_rear_npr",
          "peak_slip_angle_rear_rad", "peak_lateral_force_rear_n", "peak_slip_ratio",
          "max_lateral_accel_mps2", "accel_0_100_s", "power_oversteer_time_s"]


@pytest.fixture(scope="module")
def single_track():
    return characterise("single-track", speeds=(20.0,))


def test_single_track_reports_its_own_fiala_tyres(single_track):
    s = single_track.summary
    assert all(k in s for k in FIELDS)
    assert s["cornering_stiffness_front_npr"]["20"] == pytest.approx(132e3, rel=0.01)
    assert s["cornering_stiffness_rear_npr"]["20"] == pytest.approx(158e3, rel=0.01)
    # Fiala's plateau (within 1 % of mu F_z) starts at 0.785 x 3 mu F_z / C = 0.14 rad
    assert s["peak_slip_angle_rear_rad"] == pytest.approx(0.785 * 3 * 9341.5 / 158e3, rel=0.05)
    assert s["peak_lateral_force_rear_n"] == pytest.approx(TABLE_I.static_rear_axle_load_n,
                                                           rel=0.03)
    assert s["peak_slip_ratio"] is None  # no wheel speeds in the single-track model
    assert "contact_coverage_min" not in s
    assert s["combined_slip_max_force_over_mu_fz"] <= 1.0 + 1e-6
    assert s["launch_start_speed_mps"] == 1.0  # singular at rest: extrapolated from 1 m/s
    assert 4.0 < s["accel_0_100_s"] < 8.0
    assert s["max_lateral_accel_mps2"] == pytest.approx(9.81, rel=0.10)
    assert 0.0 < s["power_oversteer_time_s"] < 3.0


def test_cornering_stiffness_fit_reads_fiala_at_its_origin_slope():
    alpha = np.linspace(0.0, 0.1, 200)
    force = fiala_force(alpha, 132e3, 1.0, 9660.0)
    assert fit_cornering_stiffness(alpha, force, 0.5 * 9660.0) == pytest.approx(132e3, rel=0.01)


def test_plant_check_prints_json_under_plants_name(single_track, capsys, tmp_path,
                                                  monkeypatch):
    import drift_testbed.characterise.report as report

    asked = []

    def measured(text, overrides, *, speeds, progress):  # the fixture's run, not a second one
        asked.append((text, overrides, speeds))
        return single_track

    monkeypatch.setattr(report, "characterise", measured)
    code = main(["plant-check", "--plant", "single-track", "--speeds", "20", "--json",
                 "--out", str(tmp_path)])
    assert asked == [("single-track", [], (20.0,))]
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    s = report["plants"]["single-track"]
    assert set(s["cornering_stiffness_rear_npr"]) == {"20"}
    assert (tmp_path / "tyre_curves.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "plant_check.json").read_text()) == report


def test_plant_variants_and_bad_fields():
    spec, params = parse_plant("mujoco:tyre=legacy,friction_scale=0.9")
    assert spec.name == "mujoco" and params.tyre == "legacy" and params.friction_scale == 0.9
    with pytest.raises(ConfigError, match="no_such_field"):
        parse_plant("single-track:no_such_field=1")
    with pytest.raises(ConfigError, match="unknown plant"):
        parse_plant("no-such-plant")


# --- hold yaw-rate roughness ------------------------------------------------------------------
def test_yaw_rate_roughness_sees_chatter_not_motion():
    t = np.arange(0.0, 10.0, 0.01)
    smooth = 0.45 + 0.1 * np.sin(2 * math.pi * 0.5 * t)  # a slow yaw-rate swing
    assert yaw_rate_roughness(t, smooth, [[2.0, 8.0]]) < 1e-3
    rng = np.random.default_rng(0)
    fuzz = smooth + rng.normal(0.0, 0.02, t.size)  # white: 4/5 of it survives a 5-sample mean
    assert yaw_rate_roughness(t, fuzz, [[2.0, 8.0]]) == pytest.approx(0.02 * math.sqrt(0.8),
                                                                      rel=0.1)
    # only samples inside the windows count, and no window means no value
    spiky = smooth.copy()
    spiky[t < 2.0] += 1.0 * (np.arange((t < 2.0).sum()) % 2)
    assert yaw_rate_roughness(t, spiky, [[2.5, 8.0]]) < 1e-3
    assert yaw_rate_roughness(t, smooth, []) is None
