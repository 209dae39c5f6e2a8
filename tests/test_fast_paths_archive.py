"""Round 5's fast paths (docs/performance.md): the state archive's wheel data in C
against the Python, states.npz at deflate level 1 against np.savez_compressed, a sweep
worker's unflushed folder against the flushed one, and the lateral friction estimate's
compiled prediction against CasADi's virtual machine."""

from __future__ import annotations

import json
import math
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from controller.compiled import BufferedFunction, CompiledFunction
from controller.equilibrium import drift_equilibrium
from controller.friction import FrictionEstimatorSettings, LateralFrictionEstimator
from controller.vehicle import VehicleParams
from drift_testbed.outputs import write_npz
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.mujoco.plant import MujocoPlant
from drift_testbed.run_folder import (
    MARKER,
    RunFolderWriter,
    open_run_folder,
    read_run_folder,
    write_run_folder,
)
from drift_testbed.sweep.execute import execute_run

SHORT = Path(__file__).parent / "data" / "short-drift.toml"

WHEEL_FIELDS = ("slip_ratio", "slip_angle_rad", "normal_load_n", "longitudinal_force_n",
                "lateral_force_n", "in_contact")


def _same_wheels(a, b, where) -> None:
    assert (a.names, a.axles) == (b.names, b.axles)
    for field in WHEEL_FIELDS:
        x, y = np.asarray(getattr(a, field)), np.asarray(getattr(b, field))
        assert x.dtype == y.dtype and x.shape == y.shape == (4,), (where, field)
        assert x.tobytes() == y.tobytes(), (where, field, x, y)


def test_the_compiled_wheel_data_is_the_python_bit_for_bit():
    """Over a run that drifts, spins the rear wheels and then leaves the road, the C
    wheel data gives the Python's every number and contact flag, whichever runs first,
    and leaves the plant's run unchanged (it works on the scratch copy)."""
    p = MujocoPlant()
    if p._compiled_wheels is None:
        pytest.skip("no C compiler or no MuJoCo headers: only the Python path exists")
    twin = MujocoPlant()
    p.reset(PlanarState(speed_mps=15.0))
    twin.reset(PlanarState(speed_mps=15.0))
    for k in range(300):
        for plant in (p, twin):
            plant.apply(0.3 * math.sin(0.03 * k), 100.0 if k > 80 else 30.0)
            plant.step(10)
        if k % 3 == 0:  # the archive's cadence is every 4th sample; 3 walks both orders
            if k % 2:
                fast, ref = p.wheel_data(), p._wheel_data_python()
            else:
                ref, fast = p._wheel_data_python(), p.wheel_data()
            _same_wheels(fast, ref, k)
        assert p.data.qpos.tobytes() == twin.data.qpos.tobytes(), k  # twin never asked
    assert abs(p.sideslip_rad()) > 0.1  # the run drifted
    spin = np.abs(p.wheel_data().slip_ratio)
    assert spin.max() > 0.05  # and a wheel slipped
    p.data.qpos[2] += 0.5  # lifted off the road: no contact, zero forces
    fast, ref = p.wheel_data(), p._wheel_data_python()
    _same_wheels(fast, ref, "lifted")
    assert not fast.in_contact.any() and not fast.normal_load_n.any()


def test_the_compiled_wheel_data_returns_fresh_arrays():
    """The archive keeps every WheelData it is given: a later call must not change it."""
    p = MujocoPlant()
    p.reset(PlanarState(speed_mps=10.0))
    first = p.wheel_data()
    kept = [np.array(getattr(first, f)) for f in WHEEL_FIELDS]
    p.apply(0.2, 80.0)
    p.step(50)
    p.wheel_data()
    for field, was in zip(WHEEL_FIELDS, kept, strict=True):
        assert np.asarray(getattr(first, field)).tobytes() == was.tobytes(), field


# --- states.npz at deflate level 1 ---------------------------------------------------------

def _archive_like() -> dict:
    """The kinds of arrays states.npz holds: float64 columns, a (n, 17) qpos, float32
    plans with NaN padding, int64 indices, 0-d and 1-d strings, bools, an empty array."""
    rng = np.random.default_rng(5)
    plan = rng.normal(size=(40, 81, 5)).astype(np.float32)
    plan[3, 60:] = np.nan
    return {"time_s": np.arange(400) * 0.01, "x_m": rng.normal(size=400),
            "qpos": rng.normal(size=(400, 17)), "plant": np.array("mujoco"),
            "archive_every": np.array(4), "plan_sample": np.arange(0, 160, 4),
            "plan": plan, "wheel_names": np.array(["fl", "fr", "rl", "rr"]),
            "wheel_in_contact": rng.random((100, 4)) > 0.1,
            "empty": np.zeros((0, 3), np.float32), "fortran": np.asfortranarray(
                rng.normal(size=(7, 3)))}


def test_states_npz_at_level_1_holds_savez_compresseds_members_byte_for_byte(tmp_path):
    """Each member of the file (its .npy bytes) is the one np.savez_compressed writes, so
    np.load gives the same arrays (dtype, shape, order, every byte)."""
    arrays = _archive_like()
    with open(tmp_path / "new.npz", "wb") as fh:
        write_npz(fh, arrays)
    np.savez_compressed(tmp_path / "old.npz", **arrays)
    with zipfile.ZipFile(tmp_path / "new.npz") as new, zipfile.ZipFile(tmp_path / "old.npz") as old:
        assert new.namelist() == old.namelist() == [f"{k}.npy" for k in arrays]
        for name in old.namelist():
            assert new.read(name) == old.read(name), name
        assert {i.compress_type for i in new.infolist()} == {zipfile.ZIP_DEFLATED}
    with np.load(tmp_path / "new.npz", allow_pickle=False) as got:
        for key, want in arrays.items():
            assert got[key].dtype == want.dtype and got[key].shape == want.shape, key
            assert got[key].tobytes() == want.tobytes(), key


# --- a sweep worker's throwaway folder is not flushed ----------------------------------------

def test_a_sweep_worker_writes_without_fsync_and_the_store_flushes(tmp_path, monkeypatch):
    """The worker's run folder is a temporary one, read back into bytes: no fsync there.
    The stored folder (write_run_folder) flushes every file, complete.json and both
    folders, and is a complete run folder with the worker's files."""
    calls = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    res = execute_run({"run_id": "x", "scenario_text": SHORT.read_text(),
                       "scenario_source": str(SHORT), "overrides": ["duration_s=0.3"],
                       "plant": "single-track", "plots": False, "record": False})
    assert res["error"] == "" and calls == []
    assert set(res["files"]) == {"timeseries.csv", "metrics.json", "states.npz", "plant.json"}
    write_run_folder(tmp_path / "runs" / "x", res["files"], kind="drift",
                     termination="completed")
    assert len(calls) == len(res["files"]) + 3  # the files, complete.json, the 2 folders
    read_run_folder(tmp_path / "runs" / "x", "score")


def test_a_run_folder_written_without_fsync_is_the_same_folder(tmp_path, monkeypatch):
    """durable=False skips only the flushes: the same files, the same complete.json."""
    calls = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    for durable in (True, False):
        calls.clear()
        with RunFolderWriter(tmp_path / str(durable), "convergence", durable=durable) as w:
            w.write_bytes("timeseries.csv", b"time_s\n0.0\n")
            w.write_bytes("metrics.json", b"{}\n")
            w.finish(termination="completed")
        assert (len(calls) > 0) is durable
        open_run_folder(tmp_path / str(durable), "score")
    records = [json.loads((tmp_path / d / MARKER).read_text()) for d in ("True", "False")]
    assert records[0] == records[1]


# --- the lateral friction estimate's prediction compiled -------------------------------------

def _estimators(vehicle: VehicleParams):
    settings = FrictionEstimatorSettings(friction_adaptation=True, method="lateral")
    fast = LateralFrictionEstimator(settings, vehicle, 0.01, compiled=True)
    slow = LateralFrictionEstimator(settings, vehicle, 0.01)
    if not isinstance(fast._predict, CompiledFunction):
        pytest.skip("no C compiler: only the virtual machine exists")
    assert isinstance(slow._predict, BufferedFunction)
    return fast, slow


@pytest.mark.parametrize("vehicle", [VehicleParams(), VehicleParams(mass_kg=1700.0)],
                         ids=["paper", "heavier"])
def test_the_compiled_friction_prediction_is_the_virtual_machines_bit_for_bit(vehicle):
    """The predicted sideslip and its sensitivity to mu, on 4000 states across and
    beyond the envelope (slides both ways, backwards, standing, extreme mu): the C
    gives the virtual machine's every bit."""
    fast, slow = _estimators(vehicle)
    rng = np.random.default_rng(11)
    n = 4000
    xi = np.column_stack([rng.uniform(-5.0, 40.0, n), rng.uniform(-1.5, 1.5, n),
                          rng.uniform(-4.0, 4.0, n), rng.uniform(-0.7, 0.7, n),
                          rng.uniform(-10.0, 110.0, n)])
    xi[:20, 0] = 0.0  # standing
    mu = rng.uniform(0.05, 2.0, n)
    differ = 0
    for row, m in zip(xi, mu, strict=True):
        for est in (fast, slow):
            est._xi[:] = row
            est._mu_in[0] = m
            est._predict()
        got = (fast._beta_pred.tobytes(), fast._beta_sens.tobytes())
        differ += got != (slow._beta_pred.tobytes(), slow._beta_sens.tobytes())
    assert differ == 0
    assert np.isfinite(fast._beta_pred).all()


def test_the_estimate_with_the_compiled_prediction_moves_as_the_interpreted_one():
    """A slide held near the paper car's drift equilibrium on a road of mu 0.8 (the
    measured sideslip: the model's prediction at 0.8, pulled back towards the
    equilibrium, with noise): both estimators learn and move the estimate, and every
    sample's mu, floor and filter states are the same bits."""
    vehicle = VehicleParams()
    fast, slow = _estimators(vehicle)
    eq = np.array(drift_equilibrium(17.0, -0.30, vehicle).state)
    steer, throttle = float(eq[3]), float(eq[4])
    rng = np.random.default_rng(4)
    beta, learnt = float(eq[1]), 0
    for k in range(400):
        y = np.array([eq[0], beta, eq[2]]) + rng.normal(0.0, [0.02, 0.004, 0.01])
        got, want = fast.update(y), slow.update(y)
        assert _float_bits(got) == _float_bits(want), k
        for name in ("mu", "floor", "_error", "_sens", "_beta_rate", "learning"):
            assert _float_bits(getattr(fast, name)) == _float_bits(getattr(slow, name)), name
        learnt += fast.learning
        for est in (fast, slow):
            est.hold(y, steer, throttle)
        slow._xi[:] = (*y, steer, throttle)  # the road's answer (slow's buffers: reset
        slow._mu_in[0] = 0.8                 # by its next update)
        slow._predict()
        beta = float(slow._beta_pred[0]) + 0.1 * (eq[1] - float(slow._beta_pred[0]))
    assert learnt > 100 and fast.mu < 0.98  # it learnt and moved (to 0.963)


def _float_bits(value):
    if isinstance(value, bool):
        return value
    if isinstance(value, tuple):
        return tuple(_float_bits(v) for v in value)
    return float(value).hex()
