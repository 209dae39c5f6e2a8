"""drift-testbed population: the driver model, the judges, Wilson intervals, the study."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from controller.errors import ConfigError
from drift_testbed import cli
from drift_testbed.commands.population import driver_model
from drift_testbed.drivers.population import DriverModel, draw_driver
from drift_testbed.experiments.population import MAX_DRIVERS, plan_population
from drift_testbed.scenario import load, resolve
from drift_testbed.stats import wilson_interval
from drift_testbed.sweep.execute import build_scenario

DATA = Path(__file__).parent / "data"
SHORT = DATA / "short-drift.toml"


def _draw(index: int, seed: int = 1, model: DriverModel | None = None, name="paper-drift"):
    sc = load(name)
    return draw_driver(model or DriverModel(), sc.driver, sc.supervisor.full_throttle_pct,
                       sc.supervisor.deactivation_steer_tol_rad, sc.duration_s, seed, index)


# --- statistics ---------------------------------------------------------------------------

@pytest.mark.parametrize("k, n, lo, hi", [
    (0, 10, 0.0, 0.2775), (5, 10, 0.2366, 0.7634), (10, 10, 0.7225, 1.0),
    (81, 100, 0.7222, 0.8749),
])
def test_wilson_interval_matches_the_formula(k, n, lo, hi):
    a, b = wilson_interval(k, n)
    assert a == pytest.approx(lo, abs=1e-4) and b == pytest.approx(hi, abs=1e-4)


def test_wilson_interval_edges():
    assert wilson_interval(0, 0) == (None, None)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


# --- the driver model ---------------------------------------------------------------------

def test_driver_i_is_the_same_whatever_else_is_drawn():
    a, b = _draw(7), _draw(7)
    assert a == b
    assert _draw(8) != a and _draw(7, seed=2) != a


def test_every_driver_is_a_valid_scenario_and_its_windows_lie_in_the_run():
    sc = load("paper-drift")
    source = resolve("paper-drift")
    text = source.read_text()
    for i in range(12):
        d = _draw(i)
        run = build_scenario(text, str(source), [], None, d.scenario_patch())
        assert run.driver.hold_windows_s == d.hold_windows_s and run.seed == d.plant_seed
        assert all(0 <= a < b <= sc.duration_s for a, b in d.hold_windows_s)
        assert max(run.driver.throttle_pct) == 100.0  # every driver floors the pedal
        assert abs(max(d.steer_wheel_rad)) <= 3 * math.pi


def test_behaviours_follow_their_distributions():
    ds = [_draw(i) for i in range(300)]
    b = [d.behaviour for d in ds]
    lift = np.mean([x["lift"] for x in b])
    wrong = np.mean([x["wrong_way"] for x in b])
    delay = np.array([x["reaction_delay_s"] for x in b])
    assert 0.13 < lift < 0.27 and 0.05 < wrong < 0.16
    assert 0.2 < np.median(delay) < 0.3 and delay.max() <= 1.0
    shift = np.array([x["throttle_shift_s"] for x in b])
    assert abs(shift.mean()) < 0.1 and np.abs(shift).max() <= 1.5
    bw = np.array([x["steer_bandwidth_hz"] for x in b])
    assert bw.min() >= 0.5 and bw.max() <= 3.0


def test_a_wrong_way_steer_is_in_the_table_and_splits_its_window():
    d = next(x for x in (_draw(i) for i in range(200)) if x.behaviour["wrong_way"])
    assert min(d.steer_wheel_rad) < -0.2  # the wheel went the other way (left drift: +)
    # the pulse lies between two windows of the same held request
    gaps = [(a1, b0) for (_a0, a1), (b0, _b1) in zip(d.hold_windows_s, d.hold_windows_s[1:],
                                                     strict=False)]
    width = d.behaviour["wrong_way_duration_s"]
    assert any(abs((b0 - a1) - width) < 1e-3 for a1, b0 in gaps)


def test_a_lift_is_in_the_pedal_table():
    d = next(x for x in (_draw(i) for i in range(100)) if x.behaviour["lift"])
    floor = d.behaviour["floor_time_s"]
    during = [p for t, p in zip(d.throttle_time_s, d.throttle_pct, strict=True)
              if floor < t < 30]
    assert min(during) == pytest.approx(d.behaviour["lift_level_pct"], abs=0.01)


def test_noise_free_instant_drivers_follow_the_plan():
    quiet = DriverModel(reaction_delay_median_s=0.0, steer_bandwidth_min_hz=50.0,
                        steer_bandwidth_max_hz=50.0, steer_noise_max_rel=0.0,
                        steer_noise_floor_rad=0.0, request_amplitude_spread=0.0,
                        request_timing_sd_s=0.0, throttle_timing_sd_s=0.0,
                        pedal_stroke_min_s=0.01, pedal_stroke_max_s=0.01,
                        lift_probability=0.0, wrong_way_probability=0.0)
    d = _draw(0, model=quiet)
    sc = load("paper-drift")
    plan = np.interp(d.steer_time_s, sc.driver.steer_time_s, sc.driver.steer_wheel_rad)
    assert np.max(np.abs(np.array(d.steer_wheel_rad) - plan)) < 0.02
    assert d.hold_windows_s == ((5.0, 15.0), (18.0, 22.0), (25.0, 30.0))


def test_a_recorded_drive_cannot_be_a_population_timeline():
    sc = load("paper-drift", ["driver.interpolation='hold'"])
    with pytest.raises(ConfigError, match="must be 'linear'"):
        draw_driver(DriverModel(), sc.driver, 100.0, 0.05, sc.duration_s, 0, 0)


@pytest.mark.parametrize("text, message", [
    (["lift_probability=2"], "lift_probability"),
    (["grip=1"], "grip: unknown key"),
    (["steer_bandwidth_min_hz=5", "steer_bandwidth_max_hz=1"], "steer_bandwidth_max_hz"),
    (["a.b=1"], "expected FIELD=VALUE"),
])
def test_bad_driver_model_changes_name_the_field(text, message):
    with pytest.raises(ConfigError, match=message):
        driver_model(text)


# --- planning -----------------------------------------------------------------------------

def test_plans_pair_each_driver_with_an_unassisted_twin():
    text = SHORT.read_text()
    _nom, sims, plans = plan_population(text, str(SHORT), 3, 5, DriverModel(), [], None)
    assert len(sims) == 3 and len(plans) == 6
    a, u = plans[0], plans[1]
    assert a.params == {"driver": 0, "arm": "assisted"} and u.params["arm"] == "unassisted"
    assert u.overrides[-1] == "controller='driver'" and a.seed == u.seed
    assert list(u.overrides[:-1]) == list(a.overrides)
    assert a.scenario_patch == u.scenario_patch == sims[0].scenario_patch()  # the same driver
    assert len({p.run_id for p in plans}) == 6
    with pytest.raises(ConfigError, match="controller 'driver' does not assist"):
        plan_population(text, str(SHORT), 1, 0, DriverModel(), ["controller='driver'"], None)


# --- the study, end to end ----------------------------------------------------------------

def test_a_small_population_on_two_workers_and_its_resume(tmp_path, capsys):
    out = tmp_path / "pop"
    args = ["population", str(SHORT), "--drivers", "2", "--seed", "1", "--out", str(out),
            "--workers", "2", "--quiet"]
    assert cli.main(args) == 0
    s = json.loads((out / "summary.json").read_text())
    for key in ("assisted_success_rate", "assisted_success_ci95", "unassisted_success_rate",
                "unassisted_success_ci95", "failed_criteria", "success_by_behaviour",
                "success_definition", "paired_outcomes"):
        assert key in s, key
    assert s["task"] == "drift-v1" and s["success_definition"]["task"] == "drift-v1"
    assert s["drivers_finished"] == 2
    lo, hi = s["assisted_success_ci95"]
    assert 0.0 <= lo <= s["assisted_success_rate"] <= hi <= 1.0
    assert sum(s["paired_outcomes"].values()) == 2
    for f in ("results.csv", "drivers.csv", "population.json", "success_by_behaviour.png",
              "hold_errors.png"):
        assert (out / f).is_file(), f
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert len(runs) == 4 and sum("-unassisted-" in r for r in runs) == 2
    kept = sorted(p.name for p in (out / "runs" / runs[0]).iterdir())
    assert kept == ["complete.json", "metrics.json", "run.json", "timeseries.csv"]
    capsys.readouterr()
    assert cli.main(args) == 0  # again: every run reused
    assert "(4 runs reused)" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--drivers", "0"], "--drivers"),
    (["--drivers", str(MAX_DRIVERS + 1)], "--drivers"),
    (["--seed", "-1"], "--seed"),
    (["--driver-model", "wrong_way_probability=1.5"], "wrong_way_probability"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "exclude each other"),
])
def test_bad_population_arguments_exit_2_in_one_line(args, message, capsys, tmp_path):
    try:
        code = cli.main(["population", str(SHORT), "--out", str(tmp_path / "p"), *args])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "p").exists()


def test_the_unassisted_scenario_is_refused(capsys):
    assert cli.main(["population", "no-assist", "--drivers", "1"]) == 2
    assert "controller 'driver' does not assist" in capsys.readouterr().err
