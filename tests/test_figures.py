"""The PNG figures of a drift run: the phase planes are drawn at the instants the paper
means (read from the run), and what docs/results/paper-scenarios.md says about them holds
in the figure."""

from __future__ import annotations

import json

import numpy as np
import pytest

from controller.supervisor import Supervisor
from drift_testbed import cli
from drift_testbed.scenario import load
from drift_testbed.sim.recorder import Recorder
from drift_testbed.viz import plots

# one xdist worker for the module: its module-scoped fixture (the drift run the
# figures are read from) is built once, not once per worker
pytestmark = pytest.mark.xdist_group("figures")

# activation at 5 s; the first hold window of paper-drift is 7-15 s, cut here to 7-12 s
RUN_S = 12.0


@pytest.fixture(scope="module")
def drift_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    assert cli.main(["run", "paper-drift", "--out", str(out), "--quiet",
                     "--set", f"duration_s={RUN_S}"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    facts = {f["figure"]: f for f in json.loads((out / "figures.json").read_text())
             ["phase_planes"]}
    return out, metrics, facts


def test_figures_are_written_under_names_that_say_which(drift_run):
    out, _, facts = drift_run
    assert set(facts) == {"4a", "4b"}
    for name in ("time_history.png", "phase_plane_before_activation.png",
                 "phase_plane_hold.png"):
        assert (out / name).stat().st_size > 10_000, name
    assert not list(out.glob("phase_plane_*s.png"))  # no fixed-time figures any more


def test_fig4a_is_right_before_activation_with_the_pedal_floored(drift_run):
    _, metrics, facts = drift_run
    f = facts["4a"]
    sc = load("paper-drift")
    assert f["time_s"] == pytest.approx(metrics["activated_at_s"] - sc.nmpc.sample_time_s)
    assert f["throttle"] == pytest.approx(sc.supervisor.full_throttle_pct)
    # the drawn threshold is the supervisor's own test at that state and pedal
    sup = Supervisor(sc.supervisor, sc.vehicle)
    expected = sup.activation_threshold(f["speed_mps"], f["sideslip_rad"], f["throttle"])
    assert f["activation_threshold_radps"] == pytest.approx(expected, rel=2e-3)
    # docs/results/paper-scenarios.md: at the Fig. 4a instant the yaw rate is above
    # lambda r_ss,max
    assert abs(f["yaw_rate_radps"]) > f["activation_threshold_radps"]
    # ... and the only equilibrium is a saddle (the paper's saddle-node bifurcation)
    assert f["equilibria"] and all(e["kind"] != "stable" for e in f["equilibria"])


def test_fig4b_is_in_the_middle_of_the_first_hold(drift_run):
    out, metrics, facts = drift_run
    f = facts["4b"]
    lo, hi = metrics["hold_windows_s"][0]
    assert f["time_s"] == pytest.approx(0.5 * (lo + hi), abs=0.011)
    ts = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    i = int(np.argmin(np.abs(ts["time_s"] - f["time_s"])))
    assert f["steer"] == pytest.approx(ts["applied_steer_rad"][i])
    assert f["throttle"] == pytest.approx(ts["applied_throttle_pct"][i])
    assert np.isfinite(f["target"]).all()  # the NMPC target is drawn


def test_fig4b_state_is_near_the_target(drift_run):
    _out, _metrics, facts = drift_run
    f = facts["4b"]
    # the state is within 0.1 rad of beta_ref (the hold bound of the robustness sweeps,
    # docs/robustness.md), i.e. in a neighbourhood of the target, as in the paper's Fig. 4b
    assert abs(f["sideslip_rad"] - f["target"][0]) <= 0.1


def _recorder(columns: dict) -> Recorder:
    n = len(next(iter(columns.values())))
    rec = Recorder(list(columns), n)
    for i in range(n):
        rec.append({k: v[i] for k, v in columns.items()})
    return rec


def test_instants_follow_the_run_not_fixed_times():
    sc = load("paper-drift")
    t = np.arange(0, 20.0, 0.01)
    on = t >= 8.0  # activation three seconds later than the scenario's full-throttle step
    rec = _recorder({
        "time_s": t, "mode": on.astype(float), "active": on.astype(float),
        "driver_steer_rad": np.full_like(t, 1.5), "driver_throttle_pct": np.where(on, 100, 20),
        "applied_steer_rad": np.where(on, -2.0, 1.5), "applied_throttle_pct": np.full_like(t, 60),
    })
    a, b = plots.phase_plane_instants(rec, sc)
    assert a["figure"] == "4a" and a["time_s"] == pytest.approx(7.99) and a["throttle"] == 100
    # paper-drift holds its steering 5-15 s: scored from 8 + 2 s on, so the middle is 12.5 s
    assert b["figure"] == "4b" and b["time_s"] == pytest.approx(12.5)
    never = _recorder({**{k: rec.column(k) for k in rec.columns},
                       "mode": np.zeros_like(t), "active": np.zeros_like(t)})
    assert plots.phase_plane_instants(never, sc) == []


# was a strict xfail on the calibrated tyre (limit cycle beta +0.22..-0.98 rad); passes since
# branch rti (fixed linearisation, HPIPM speed_abs): max |beta| 0.87 rad
def test_phase_plane_is_framed_on_the_data(drift_run):
    out, _, _ = drift_run
    sc = load("paper-drift")
    ts = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    rec = _recorder({k: ts[k] for k in ts.dtype.names})
    for instant in plots.phase_plane_instants(rec, sc):
        portrait, state, trajectory, _target, facts = plots.phase_plane_at_instant(
            rec, instant, sc.vehicle, sc.supervisor.activation_lambda)
        b0, b1, r0, r1 = portrait.beta[0], portrait.beta[-1], portrait.r[0], portrait.r[-1]
        # tighter than the portrait's default +/-1 rad x +/-1.5 rad/s, around what is drawn
        assert b1 - b0 < 1.5 and r1 - r0 < 2.0
        pts = [state, *trajectory] + [(e["sideslip_rad"], e["yaw_rate_radps"])
                                      for e in facts["equilibria"]]
        for b, r in pts:
            assert b0 < b < b1 and r0 < r < r1


def _clear_of_each_other(fig, title, *artists) -> None:
    """Drawn, the title is above every artist and every artist is inside the figure."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    top = title.get_window_extent(renderer)
    assert top.y1 <= page.y1 and top.x0 >= page.x0 and top.x1 <= page.x1
    for a in artists:
        box = a.get_tightbbox(renderer)
        assert box.y1 <= top.y0, a  # nothing reaches into the title
        assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0, a


def test_figures_keep_their_titles_and_legends_inside(drift_run):
    """The fixed margins (no tight_layout) leave room for what is drawn: the 12 s run fails
    its verdict, so the time history's title has the reasons on extra lines; the phase
    planes' legends below the axes have up to four rows."""
    import matplotlib.pyplot as plt

    out, metrics, _ = drift_run
    assert not metrics["verdict"]["passed"]  # the long title
    sc = load("paper-drift")
    ts = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    rec = _recorder({k: ts[k] for k in ts.dtype.names})
    fig = plots.time_history(rec, "paper-drift on mujoco:rwd_car", [(4.99, "Fig. 4a")],
                             metrics)
    assert fig._suptitle.get_text().count("\n") >= 2
    _clear_of_each_other(fig, fig._suptitle, *fig.axes, *(ax.get_legend() for ax in fig.axes))
    plt.close(fig)
    for instant in plots.phase_plane_instants(rec, sc):
        portrait, state, trajectory, target, _ = plots.phase_plane_at_instant(
            rec, instant, sc.vehicle, sc.supervisor.activation_lambda)
        fig = plots.phase_plane(portrait, state, "a title\non two lines", trajectory, target)
        (ax,) = fig.axes
        _clear_of_each_other(fig, fig._suptitle, ax, ax.get_legend())
        plt.close(fig)
