"""`drift-testbed population`: many simulated drivers, with and without assistance.

Every driver of drift_testbed.drivers.population is run twice, as sweep runs on
the sweep's engine (drift_testbed.sweep.execute.execute_run on local processes or
Dask, stored in DIR/runs/<id>/ and resumed the sweep way): with the scenario's
controller ("assisted") and with controller "driver" (no assistance), on the
same plant seed. The two successes:

- assisted: the sweep's success (drift_testbed.sweep.success.run_success): the
  supervisor activated, no spin-out, the hold sideslip RMS error over the
  driver's held requests (inside the active span, 2 s settling skipped) <= 0.1 rad,
  authority handed back (which needs |beta| <= 0.02 rad, filtered, for 1 s with
  the wheel centred and the pedal released), the run ended normally;
- unassisted: the same task without a supervisor: no spin-out, the sideslip held
  near what the driver asked for (RMS of beta - kappa_beta delta_d over the same
  windows, 2 s settling skipped, <= 0.1 rad), recovered to straight driving after
  the last request (the supervisor's deactivation test on beta: filtered |beta|
  <= 0.02 rad for 1 s while moving), the run ended normally.

Both are also scored on the task definition (assisted_task_success_rate, the
unassisted rule applied to the assisted runs) and on survival alone (no spin-out,
recovered, ended normally), so the comparison can be read at both strictness.
Rates come with Wilson 95 % intervals.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from controller.errors import ConfigError
from drift_testbed.drivers.population import DriverModel, draw_driver
from drift_testbed.experiments.metrics import SETTLING_S, rms, steady_steering_spans
from drift_testbed.outputs import write_json
from drift_testbed.sim.loop import SPIN_MIN_SPEED_MPS
from drift_testbed.stats import wilson_interval
from drift_testbed.sweep.execute import build_scenario
from drift_testbed.sweep.plan import MAX_RUNS, RunPlan, code_fingerprint
from drift_testbed.sweep.run import execute_tasks
from drift_testbed.sweep.store import write_csv
from drift_testbed.sweep.success import SUCCESS_HOLD_SIDESLIP_RMS_RAD, run_success

# Each driver is two runs; a sweep's run bound applies to the runs.
MAX_DRIVERS = MAX_RUNS // 2
ARMS = ("assisted", "unassisted")
JUDGES = {"assisted": "drift_testbed.drivers.population_study:judge_assisted",
          "unassisted": "drift_testbed.drivers.population_study:judge_unassisted"}
# the per-run files kept: the figures and qpos arrays of hundreds of runs are not needed
KEEP_FILES = ["metrics.json", "timeseries.csv"]
DEFINITIONS = {
    "assisted": "sweep success (drift_testbed.sweep.success): activated, not spun out, hold "
                f"beta RMS <= {SUCCESS_HOLD_SIDESLIP_RMS_RAD} rad over the driver's held "
                "requests inside the active span (2 s settling skipped), deactivated, ended "
                "normally",
    "unassisted": "task success: not spun out, RMS of beta - kappa_beta * delta_d <= "
                  f"{SUCCESS_HOLD_SIDESLIP_RMS_RAD} rad over the driver's held requests (2 s "
                  "settling skipped), recovered to straight driving after the last request "
                  "(low-passed |beta| <= the supervisor's 0.02 rad for its 1 s dwell while "
                  "moving), ended normally",
    "survival": "not spun out, recovered to straight driving (as above), ended normally",
}


# --- judging one run (runs in the workers) --------------------------------------------------

def task_metrics(scenario, recorder) -> dict:
    """The unassisted task's measures of one run (any controller)."""
    t = recorder.column("time_s")
    beta = recorder.column("sideslip_rad")
    v = recorder.column("speed_mps")
    delta = recorder.column("driver_steer_rad")
    sup = scenario.supervisor
    windows = [tuple(w) for w in (scenario.driver.hold_windows_s or ())]
    scored = np.zeros(t.size, dtype=bool)
    for lo, hi in windows:
        scored |= (t >= lo + SETTLING_S) & (t <= hi)
    err = beta - sup.sideslip_gain * delta
    after = max((hi for _lo, hi in windows), default=0.0)
    return {"request_hold_sideslip_rms_error_rad": rms(err[scored]) if scored.any() else None,
            "request_hold_samples": int(scored.sum()),
            "recovered_at_s": recovered_at(t, beta, v, after, sup, scenario.nmpc.sample_time_s)}


def recovered_at(t, beta, v, after_s: float, sup, sample_time_s: float) -> float | None:
    """First time after after_s at which |beta|, low-passed as the supervisor does
    (deactivation_filter_time_s), has stayed within deactivation_sideslip_tol_rad for
    deactivation_dwell_s while the car moved; None if never."""
    tf = sup.deactivation_filter_time_s
    alpha = 1.0 if tf == 0 else min(1.0, sample_time_s / tf)
    filtered = 0.0
    since = None
    for k in range(t.size):
        filtered = beta[k] if k == 0 else filtered + alpha * (beta[k] - filtered)
        calm = (t[k] >= after_s and abs(filtered) <= sup.deactivation_sideslip_tol_rad
                and v[k] > SPIN_MIN_SPEED_MPS)
        if not calm:
            since = None
            continue
        since = t[k] if since is None else since
        if t[k] - since >= sup.deactivation_dwell_s - 1e-9:
            return float(t[k])
    return None


def task_verdict(metrics: dict) -> tuple[bool, str]:
    term = metrics.get("termination")
    if term != "completed":
        return False, "spun out" if term == "spun_out" else term.replace("_", " ")
    if metrics.get("spun_out"):
        return False, "spun out"
    hold = metrics.get("request_hold_sideslip_rms_error_rad")
    if hold is None:
        return False, "no hold window scored"
    if not hold <= SUCCESS_HOLD_SIDESLIP_RMS_RAD:
        return False, f"request beta RMS > {SUCCESS_HOLD_SIDESLIP_RMS_RAD} rad"
    if metrics.get("recovered_at_s") is None:
        return False, "not recovered"
    return True, ""


def survival_verdict(metrics: dict) -> bool:
    return (metrics.get("termination") == "completed" and not metrics.get("spun_out")
            and metrics.get("recovered_at_s") is not None)


def judge_assisted(scenario, result) -> tuple[dict, bool, str]:
    extra = task_metrics(scenario, result.recorder)
    merged = {**result.metrics, **extra}
    extra["task_success"], extra["task_failure_reason"] = task_verdict(merged)
    extra["survived"] = survival_verdict(merged)
    ok, reason = run_success(merged)
    return extra, ok, reason


def judge_unassisted(scenario, result) -> tuple[dict, bool, str]:
    extra = task_metrics(scenario, result.recorder)
    merged = {**result.metrics, **extra}
    ok, reason = task_verdict(merged)
    extra["task_success"], extra["task_failure_reason"] = ok, reason
    extra["survived"] = survival_verdict(merged)
    return extra, ok, reason


# --- the study ------------------------------------------------------------------------------

@dataclasses.dataclass
class PopulationOutcome:
    rows: list[dict]
    summary: dict
    executed: int
    reused: int
    lost: list[str]
    interrupted: bool


def _run_id(index: int, arm: str, text: str, overrides, plant) -> str:
    # hashes what determines the run, so a changed scenario, model or code is recomputed
    h = hashlib.sha1(json.dumps([text, list(overrides), plant,
                                 code_fingerprint()]).encode()).hexdigest()
    return f"{index:05d}-{arm}-{h[:10]}"


def plan_population(text: str, source: str, drivers: int, seed: int, model: DriverModel,
                    base_overrides: list[str], plant: str | None):
    """(drivers, plans): each driver's draw and its two runs (assisted, unassisted)."""
    if not 1 <= drivers <= MAX_DRIVERS:
        raise ConfigError(f"--drivers: must be in [1, {MAX_DRIVERS}], got {drivers}")
    nominal = build_scenario(text, source, base_overrides, plant)
    if nominal.kind != "drift":
        raise ConfigError(f"{source}: a population needs kind = 'drift', got {nominal.kind!r}")
    spans = steady_steering_spans(nominal.driver, nominal.supervisor.deactivation_steer_tol_rad,
                                  nominal.duration_s)
    if not any(b - a > SETTLING_S for a, b in spans):
        # every driver would fail with "no hold window scored": a fact about the scenario,
        # not a result about the drivers or the controller. Not metrics.hold_windows: that
        # clips at the run's end, while task_metrics scores the driver's windows unclipped
        raise ConfigError(f"{source}: its driver never holds a steering request (beyond "
                          f"supervisor.deactivation_steer_tol_rad) for more than {SETTLING_S:g} s, "
                          "so no drift hold can be scored; give a drift request or "
                          "[driver] hold_windows_s")
    if nominal.controller == "driver":
        raise ConfigError(f"{source}: the scenario's controller is 'driver' (no assistance): "
                          "give a scenario with the controller to assess")
    sims, plans = [], []
    for i in range(drivers):
        sim = draw_driver(model, nominal.driver, nominal.supervisor.full_throttle_pct,
                          nominal.supervisor.deactivation_steer_tol_rad, nominal.duration_s,
                          seed, i)
        sims.append(sim)
        for j, arm in enumerate(ARMS):
            ov = [*base_overrides, *sim.overrides()]
            if arm == "unassisted":
                ov.append("controller='driver'")
            plans.append(RunPlan(2 * i + j, _run_id(i, arm, text, ov, plant), sim.plant_seed,
                                 {"driver": i, "arm": arm}, tuple(ov)))
    return nominal, sims, plans


def run_population(scenario_path: Path, out: Path, *, drivers: int, seed: int,
                   model: DriverModel | None = None, base_overrides: list[str] | None = None,
                   plant: str | None = None, workers: int | None = None,
                   scheduler: str | None = None, plots: bool = True,
                   progress: Callable[[float, str], None] | None = None) -> PopulationOutcome:
    model = model or DriverModel()
    base_overrides = list(base_overrides or [])
    text = scenario_path.read_text()
    source = str(scenario_path)
    nominal, sims, plans = plan_population(text, source, drivers, seed, model,
                                           base_overrides, plant)
    # every run's scenario is checked here, and the first plant built: a bad override or
    # a model that does not compile stops before any work, in one line
    checked = [build_scenario(text, source, list(p.overrides), plant) for p in plans]
    checked[0].build_plant()
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    write_json(out / "population.json", {
        "scenario": source, "scenario_name": nominal.name, "plant": nominal.plant_name,
        "controller": nominal.controller, "drivers": drivers, "seed": seed,
        "set": base_overrides, "driver_model": dataclasses.asdict(model), "runs": len(plans)})
    _write_drivers_csv(out / "drivers.csv", sims)
    done = {p.run_id for p in plans if (runs_dir / p.run_id / "run.json").is_file()}
    todo = [p for p in plans if p.run_id not in done]
    by_id = {p.run_id: p for p in plans}
    tasks = [{"run_id": p.run_id, "scenario_text": text, "scenario_source": source,
              "overrides": list(p.overrides), "plant": plant, "plots": False,
              "record": False, "judge": JUDGES[p.params["arm"]], "keep": KEEP_FILES}
             for p in todo]
    finished = len(done)

    def report(detail: str = "") -> None:
        if progress is not None:
            progress(finished / max(len(plans), 1),
                     f"{finished}/{len(plans)} runs ({drivers} drivers x 2){detail}")

    def stored(_res: dict) -> None:
        nonlocal finished
        finished += 1
        report()

    report(f", {len(done)} already done" if done else "")
    lost, interrupted = execute_tasks(tasks, by_id, runs_dir, workers=workers,
                                      scheduler=scheduler, on_stored=stored)
    rows = collect_driver_rows(runs_dir, sims, plans)
    summary = summarise_population(rows, nominal, drivers, seed, model)
    _write_results_csv(out / "results.csv", rows)
    write_json(out / "summary.json", summary)
    if plots and rows:
        population_figures(out, rows)
    return PopulationOutcome(rows, summary, finished - len(done), len(done), lost, interrupted)


# --- rows, summary, files -------------------------------------------------------------------

ARM_FIELDS = ["success", "failure_reason", "task_success", "task_failure_reason", "survived",
              "hold_sideslip_rms_error_rad", "request_hold_sideslip_rms_error_rad",
              "activated_at_s", "deactivated_at_s", "recovered_at_s", "spun_out",
              "max_abs_sideslip_rad", "termination", "error"]


def _read_arm(folder: Path) -> dict | None:
    if not (folder / "run.json").is_file():
        return None
    rec = json.loads((folder / "run.json").read_text())
    m = {}
    if (folder / "metrics.json").is_file():
        m = json.loads((folder / "metrics.json").read_text())
    return {"success": bool(rec["success"]), "failure_reason": rec["failure_reason"],
            "error": rec["error"], **{k: m.get(k) for k in ARM_FIELDS
                                      if k not in ("success", "failure_reason", "error")}}


def collect_driver_rows(runs_dir: Path, sims, plans) -> list[dict]:
    """One row per driver whose two runs are both finished: behaviours + both arms."""
    by_driver: dict[int, dict] = {}
    for p in plans:
        arm = _read_arm(runs_dir / p.run_id)
        if arm is not None:
            by_driver.setdefault(p.params["driver"], {})[p.params["arm"]] = arm
    rows = []
    for sim in sims:
        arms = by_driver.get(sim.index, {})
        if set(arms) != set(ARMS):
            continue
        row = {"driver": sim.index, "plant_seed": sim.plant_seed, **sim.behaviour}
        for arm in ARMS:
            row.update({f"{arm}_{k}": v for k, v in arms[arm].items()})
        rows.append(row)
    return rows


def _rate(flags: list[bool]) -> dict:
    n, k = len(flags), sum(bool(f) for f in flags)
    lo, hi = wilson_interval(k, n)
    return {"successes": k, "n": n, "rate": k / n if n else None,
            "ci95": None if lo is None else [lo, hi]}


BEHAVIOUR_BINS = {
    # (name, kind): "flag" (no / yes) or "tertile" (thirds of the drawn values)
    "reaction_delay_s": "tertile", "steer_bandwidth_hz": "tertile",
    "steer_noise_rel": "tertile", "request_amplitude_max_dev": "tertile",
    "request_shift_max_s": "tertile", "throttle_shift_s": "tertile",
    "lift": "flag", "wrong_way": "flag",
}


def _bins(rows: list[dict], name: str, kind: str) -> list[tuple[str, list[dict]]]:
    if kind == "flag":
        return [(f"{name}=no", [r for r in rows if not r[name]]),
                (f"{name}=yes", [r for r in rows if r[name]])]
    vals = np.array([r[name] for r in rows], dtype=float)
    if vals.size < 3:
        return [(f"{name} all", rows)]
    edges = np.quantile(vals, [0, 1 / 3, 2 / 3, 1])
    out = []
    for i, (lo, hi) in enumerate(zip(edges, edges[1:], strict=False)):
        sel = [r for r, v in zip(rows, vals, strict=True)
               if (lo <= v <= hi if i == 2 else lo <= v < hi)]
        out.append((f"{name} {lo:.3g} to {hi:.3g}", sel))
    return out


def _stats(values) -> dict | None:
    x = np.array([v for v in values if v is not None], dtype=float)
    if not x.size:
        return None
    return {"n": int(x.size), "median": float(np.median(x)),
            "p90": float(np.quantile(x, 0.9)), "max": float(x.max())}


def summarise_population(rows: list[dict], nominal, drivers: int, seed: int,
                         model: DriverModel) -> dict:
    a = _rate([r["assisted_success"] for r in rows])
    u = _rate([r["unassisted_success"] for r in rows])
    at = _rate([r["assisted_task_success"] for r in rows])
    asv = _rate([r["assisted_survived"] for r in rows])
    usv = _rate([r["unassisted_survived"] for r in rows])
    modes: dict = {}
    for arm in ARMS:
        counts: dict[str, int] = {}
        for r in rows:
            if not r[f"{arm}_success"]:
                key = r[f"{arm}_failure_reason"] or "unknown"
                if key.startswith("hold beta RMS"):
                    key = f"hold beta RMS > {SUCCESS_HOLD_SIDESLIP_RMS_RAD} rad"
                counts[key] = counts.get(key, 0) + 1
        modes[arm] = dict(sorted(counts.items(), key=lambda kv: -kv[1]))
    paired = {"both": 0, "assisted_only": 0, "unassisted_only": 0, "neither": 0}
    for r in rows:
        key = {(True, True): "both", (True, False): "assisted_only",
               (False, True): "unassisted_only", (False, False): "neither"}[
            (bool(r["assisted_success"]), bool(r["unassisted_success"]))]
        paired[key] += 1
    by_behaviour = {}
    for name, kind in BEHAVIOUR_BINS.items():
        entries = []
        for label, sel in _bins(rows, name, kind):
            ra, ru = _rate([r["assisted_success"] for r in sel]), _rate(
                [r["unassisted_success"] for r in sel])
            entries.append({"bin": label, "drivers": len(sel),
                            "assisted_success_rate": ra["rate"], "assisted_ci95": ra["ci95"],
                            "unassisted_success_rate": ru["rate"],
                            "unassisted_ci95": ru["ci95"]})
        by_behaviour[name] = entries
    return {
        "scenario": nominal.name, "plant": nominal.plant_name,
        "controller": nominal.controller, "drivers_planned": drivers,
        "drivers_finished": len(rows), "seed": seed,
        "assisted_success_rate": a["rate"], "assisted_success_ci95": a["ci95"],
        "assisted_successes": a["successes"],
        "unassisted_success_rate": u["rate"], "unassisted_success_ci95": u["ci95"],
        "unassisted_successes": u["successes"],
        "assisted_task_success_rate": at["rate"], "assisted_task_success_ci95": at["ci95"],
        "assisted_survival_rate": asv["rate"], "assisted_survival_ci95": asv["ci95"],
        "unassisted_survival_rate": usv["rate"], "unassisted_survival_ci95": usv["ci95"],
        "interval": "Wilson score interval, 95 %",
        "success_definition": DEFINITIONS,
        "failure_modes": modes,
        "paired_outcomes": paired,
        "success_by_behaviour": by_behaviour,
        "hold_sideslip_rms_error_rad": {
            "assisted": _stats(r["assisted_hold_sideslip_rms_error_rad"] for r in rows),
            "assisted_request": _stats(r["assisted_request_hold_sideslip_rms_error_rad"]
                                       for r in rows),
            "unassisted_request": _stats(r["unassisted_request_hold_sideslip_rms_error_rad"]
                                         for r in rows)},
        "errored_runs": sum(bool(r[f"{arm}_error"]) for r in rows for arm in ARMS),
        "driver_model": dataclasses.asdict(model),
    }


def _write_drivers_csv(path: Path, sims) -> None:
    if not sims:
        return
    cols = ["driver", "plant_seed", *sims[0].behaviour]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for s in sims:
            w.writerow({"driver": s.index, "plant_seed": s.plant_seed,
                        **{k: "" if v is None else v for k, v in s.behaviour.items()}})


def _write_results_csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        path.write_text("")
        return
    write_csv(path, rows, list(rows[0]))


# --- figures --------------------------------------------------------------------------------

def population_figures(out: Path, rows: list[dict]) -> list[Path]:
    """success_by_behaviour.png (both arms per behaviour bin, Wilson 95 % bars) and
    hold_errors.png (distributions of the hold errors, the success threshold)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    names = list(BEHAVIOUR_BINS)
    cols = 4
    nrows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(3.4 * cols, 3.0 * nrows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        bins = _bins(rows, name, BEHAVIOUR_BINS[name])
        x = np.arange(len(bins))
        for off, arm, color in ((-0.2, "assisted", "tab:green"),
                                (0.2, "unassisted", "tab:red")):
            rates, lo, hi = [], [], []
            for _label, sel in bins:
                r = _rate([s[f"{arm}_success"] for s in sel])
                rate = r["rate"] if r["rate"] is not None else 0.0
                ci = r["ci95"] or [rate, rate]
                rates.append(rate)
                lo.append(rate - ci[0])
                hi.append(ci[1] - rate)
            ax.bar(x + off, rates, width=0.4, color=color, label=arm,
                   yerr=[lo, hi], capsize=3, error_kw={"lw": 0.8})
        ax.set_xticks(x, [f"{label.split(' ', 1)[-1].split('=')[-1]}\n(n={len(sel)})"
                          for label, sel in bins], fontsize=7)
        ax.set_ylim(0, 1.05)
        ax.set_title(name, fontsize=9)
        ax.tick_params(axis="y", labelsize=7)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    axes[0, 0].set_ylabel("success rate", fontsize=8)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="upper right", ncols=2)
    fig.suptitle(f"success by behaviour ({len(rows)} drivers, Wilson 95 % intervals)",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.savefig(out / "success_by_behaviour.png", dpi=100)
    plt.close(fig)
    written.append(out / "success_by_behaviour.png")

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4))
    thr = SUCCESS_HOLD_SIDESLIP_RMS_RAD
    series = [("assisted: hold beta RMS (sweep)", "assisted_hold_sideslip_rms_error_rad",
               "tab:green"),
              ("unassisted: beta - kappa delta_d RMS", "unassisted_request_hold_sideslip_rms_"
               "error_rad", "tab:red")]
    data = [np.array([r[k] for r in rows if r[k] is not None], dtype=float)
            for _l, k, _c in series]
    top = max([float(d.max()) for d in data if d.size] + [2 * thr])
    bins = np.arange(0.0, top + thr / 4, thr / 4)
    for (label, _k, color), d in zip(series, data, strict=True):
        if d.size:
            ax.hist(d, bins=bins, alpha=0.6, color=color, label=f"{label} (n={d.size})")
    ax.axvline(thr, color="k", ls="--", lw=1, label="success threshold")
    ax.set_xlabel("sideslip RMS error over the held requests [rad]")
    ax.set_ylabel("drivers")
    ax.legend(fontsize=8)
    ax.set_title("hold errors (a run that spun out before a window has none)", fontsize=9)
    peak_bins = np.linspace(0.0, 1.1, 23)
    for arm, color in (("assisted", "tab:green"), ("unassisted", "tab:red")):
        peaks = np.array([r[f"{arm}_max_abs_sideslip_rad"] for r in rows
                          if r[f"{arm}_max_abs_sideslip_rad"] is not None], dtype=float)
        spun = sum(bool(r[f"{arm}_spun_out"]) for r in rows)
        ax2.hist(np.minimum(peaks, 1.09), bins=peak_bins, alpha=0.6, color=color,
                 label=f"{arm} (spun out: {spun}/{len(rows)})")
    ax2.axvline(1.0, color="k", ls="--", lw=1, label="spin-out (1 rad)")
    ax2.set_xlabel("largest |beta| while moving [rad]")
    ax2.legend(fontsize=8)
    ax2.set_title("peak sideslip", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "hold_errors.png", dpi=100)
    plt.close(fig)
    written.append(out / "hold_errors.png")
    return written

