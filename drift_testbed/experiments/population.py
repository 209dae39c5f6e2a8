"""`drift-testbed population`: many simulated drivers, with and without assistance.

Every driver of drift_testbed.drivers.population is run twice, as sweep runs on
the sweep's engine (drift_testbed.sweep.execute.execute_run on local processes or
Dask, stored in DIR/runs/<id>/ and resumed the sweep way): with the scenario's
controller ("assisted") and with controller "driver" (no assistance), on the
same plant seed. Both arms are judged by the scenario's one task verdict
(drift_testbed.tasks, `drift-v1` by default): the assisted arm with its assistance
criteria (activation, hand-back), the unassisted arm without them (recovery is then
the car driving straight again after the last request). "Survived" is the verdict's
safety part: ran to its end, did not spin, recovered. Rates come with Wilson 95 %
intervals.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from controller.errors import ConfigError
from drift_testbed.config import read_text_file
from drift_testbed.controllers.registry import get_controller_spec
from drift_testbed.drivers.population import DriverModel, draw_driver
from drift_testbed.folder_lock import lock_output_folder
from drift_testbed.outputs import OutputError, describe_os_error, write_json, write_text
from drift_testbed.stats import wilson_interval
from drift_testbed.sweep.execute import build_scenario, plan_scenario, run_task
from drift_testbed.sweep.plan import MAX_RUNS, RunPlan, run_id_of
from drift_testbed.sweep.run import execute_tasks
from drift_testbed.sweep.store import StoredRun, scan_store, write_csv
from drift_testbed.tasks.metrics import SETTLING_S, request_spans, scored_windows
from drift_testbed.viz import pyplot

# Each driver is two runs; a sweep's run bound applies to the runs.
MAX_DRIVERS = MAX_RUNS // 2
ARMS = ("assisted", "unassisted")
# the per-run files kept: the figures and qpos arrays of hundreds of runs are not needed
KEEP_FILES = ["metrics.json", "timeseries.csv"]
# the verdict's criteria that make up "survived": the car is in one piece and straight
SURVIVAL_CRITERIA = ("ran_to_end", "max_abs_sideslip_rad")


def survived(metrics: dict) -> bool:
    """The verdict's safety part: ran to its end, did not spin, and recovered (handed back
    or, unassisted, driving straight) after the last request, however slowly."""
    verdict = metrics.get("verdict") or {}
    passed = {c["name"]: c["passed"] for c in verdict.get("criteria", [])}
    recovery = metrics.get("recovery") or {}
    return (all(passed.get(k, False) for k in SURVIVAL_CRITERIA)
            and recovery.get("handed_back_at_s") is not None)


# --- the study ------------------------------------------------------------------------------

@dataclasses.dataclass
class PopulationOutcome:
    rows: list[dict]
    summary: dict
    executed: int
    reused: int
    lost: list[str]
    interrupted: bool
    #: stored runs that were damaged (files cut, emptied, not parsing) and so rerun
    rerun_damaged: list[str] = dataclasses.field(default_factory=list)


def plan_population(text: str, source: str, drivers: int, seed: int, model: DriverModel,
                    base_overrides: list[str], plant: str | None):
    """(drivers, plans): each driver's draw and its two runs (assisted, unassisted)."""
    if not 1 <= drivers <= MAX_DRIVERS:
        raise ConfigError(f"--drivers: must be in [1, {MAX_DRIVERS}], got {drivers}")
    nominal = build_scenario(text, source, base_overrides, plant)
    if nominal.kind != "drift":
        raise ConfigError(f"{source}: a population needs kind = 'drift', got {nominal.kind!r}")
    sup = nominal.supervisor
    spans = request_spans(nominal.driver, sup.deactivation_steer_tol_rad,
                          sup.full_throttle_pct, nominal.duration_s)
    if not scored_windows(spans, math.inf):
        # every driver would fail with "no hold scored": a fact about the scenario's driver,
        # not a result about the drivers or the controller (a run cut shorter than its
        # request is the caller's choice, scored on what it ran)
        raise ConfigError(f"{source}: its driver never holds a steering request (beyond "
                          f"supervisor.deactivation_steer_tol_rad, at full throttle) for more "
                          f"than {SETTLING_S:g} s, so no drift hold can be scored; give a drift "
                          "request or [driver] hold_windows_s")
    if not get_controller_spec(nominal.controller).assists:
        raise ConfigError(f"{source}: the scenario's controller {nominal.controller!r} does not "
                          "assist (the unassisted arm is the comparison); "
                          "give a scenario with the controller to assess")
    sims, plans = [], []
    for i in range(drivers):
        sim = draw_driver(model, nominal.driver, nominal.supervisor.full_throttle_pct,
                          nominal.supervisor.deactivation_steer_tol_rad, nominal.duration_s,
                          seed, i)
        sims.append(sim)
        patch = sim.scenario_patch()
        for j, arm in enumerate(ARMS):
            ov = [*base_overrides]
            if arm == "unassisted":
                ov.append("controller='driver'")
            plans.append(RunPlan(2 * i + j, run_id_of(i, text, ov, plant, arm, patch),
                                 sim.plant_seed, {"driver": i, "arm": arm}, tuple(ov), patch))
    return nominal, sims, plans


def run_population(scenario_path: Path, out: Path, *, drivers: int, seed: int,
                   model: DriverModel | None = None, base_overrides: list[str] | None = None,
                   plant: str | None = None, workers: int | None = None,
                   scheduler: str | None = None, plots: bool = True,
                   progress: Callable[[float, str], None] | None = None) -> PopulationOutcome:
    model = model or DriverModel()
    base_overrides = list(base_overrides or [])
    text = read_text_file(scenario_path, "scenario file")
    source = str(scenario_path)
    nominal, sims, plans = plan_population(text, source, drivers, seed, model,
                                           base_overrides, plant)
    # every run's scenario is checked here, and the first plant built: a bad override or
    # a model that does not compile stops before any work, in one line
    checked = [plan_scenario(p, text, source, plant) for p in plans]
    checked[0].build_plant()
    with lock_output_folder(out, "population"):  # one writer per folder, to the end
        return _execute_population(out, text, source, nominal, sims, plans, drivers=drivers,
                                   seed=seed, model=model, base_overrides=base_overrides,
                                   plant=plant, workers=workers, scheduler=scheduler,
                                   plots=plots, progress=progress)


def _execute_population(out: Path, text: str, source: str, nominal, sims, plans, *,
                        drivers: int, seed: int, model: DriverModel, base_overrides: list[str],
                        plant, workers, scheduler, plots: bool,
                        progress) -> PopulationOutcome:
    runs_dir = out / "runs"
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(runs_dir, describe_os_error(exc), "nothing") from exc
    write_json(out / "population.json", {
        "scenario": source, "scenario_name": nominal.name, "plant": nominal.plant_name,
        "controller": nominal.controller, "drivers": drivers, "seed": seed,
        "set": base_overrides, "driver_model": dataclasses.asdict(model), "runs": len(plans)})
    _write_drivers_csv(out / "drivers.csv", sims)
    scan = scan_store(runs_dir, plans, "population")
    if scan.damaged:
        print(f"drift-testbed population: {scan.damaged_text()}", file=sys.stderr)
    done = set(scan.reusable)
    todo = [p for p in plans if p.run_id not in done]
    by_id = {p.run_id: p for p in plans}
    tasks = [run_task(p, text, source, plant, keep=KEEP_FILES) for p in todo]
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
    try:
        lost, interrupted = execute_tasks(tasks, by_id, runs_dir, workers=workers,
                                          scheduler=scheduler, on_stored=stored)
    except OutputError as exc:
        raise exc.with_kept(f"{finished} of {len(plans)} runs, each complete, in {runs_dir} "
                            "(run the same command again to continue)") from None
    rows = collect_driver_rows(runs_dir, sims, plans)
    summary = summarise_population(rows, nominal, drivers, seed, model)
    _write_results_csv(out / "results.csv", rows)
    write_json(out / "summary.json", summary)
    if plots and rows:
        population_figures(out, rows, nominal.task)
    return PopulationOutcome(rows, summary, finished - len(done), len(done), lost, interrupted,
                             [rid for rid, _ in scan.damaged])


# --- rows, summary, files -------------------------------------------------------------------

ARM_FIELDS = ["success", "failure_reason", "failed_criteria", "survived",
              "hold_sideslip_rms_error_rad", "throttle_spread_max_pct", "steer_spread_max_rad",
              "settling_time_s", "recovery_time_s", "activated_at_s", "deactivated_at_s",
              "spun_out", "max_abs_sideslip_rad", "termination", "error"]


def _arm(stored: StoredRun) -> dict:
    rec, m = stored.record, stored.metrics or {}
    row = {**rec.get("metrics", {}), "termination": m.get("termination"),
           "survived": survived(m) if m else False,
           "failed_criteria": ";".join(rec.get("failed_criteria", []))}
    return {"success": bool(rec["success"]), "failure_reason": rec["failure_reason"],
            "error": rec["error"], **{k: row.get(k) for k in ARM_FIELDS
                                      if k not in ("success", "failure_reason", "error")}}


def collect_driver_rows(runs_dir: Path, sims, plans) -> list[dict]:
    """One row per driver whose two runs are both stored whole: behaviours + both arms."""
    scan = scan_store(runs_dir, plans, "population")
    by_driver: dict[int, dict] = {}
    for p in plans:
        stored = scan.reusable.get(p.run_id)
        if stored is not None:
            by_driver.setdefault(p.params["driver"], {})[p.params["arm"]] = _arm(stored)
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
    asv = _rate([r["assisted_survived"] for r in rows])
    usv = _rate([r["unassisted_survived"] for r in rows])
    modes: dict = {}
    for arm in ARMS:
        counts: dict[str, int] = {}
        for r in rows:
            if not r[f"{arm}_success"]:
                for key in (r[f"{arm}_failed_criteria"] or "error").split(";"):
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
        "assisted_survival_rate": asv["rate"], "assisted_survival_ci95": asv["ci95"],
        "unassisted_survival_rate": usv["rate"], "unassisted_survival_ci95": usv["ci95"],
        "interval": "Wilson score interval, 95 %",
        "task": nominal.task.id,
        "success_definition": {"task": nominal.task.id,
                               "thresholds": dataclasses.asdict(nominal.task.thresholds),
                               "survived": "ran to its end, did not spin, recovered"},
        "failed_criteria": modes,
        "paired_outcomes": paired,
        "success_by_behaviour": by_behaviour,
        "hold_sideslip_rms_error_rad": {
            arm: _stats(r[f"{arm}_hold_sideslip_rms_error_rad"] for r in rows) for arm in ARMS},
        "errored_runs": sum(bool(r[f"{arm}_error"]) for r in rows for arm in ARMS),
        "driver_model": dataclasses.asdict(model),
    }


def _write_drivers_csv(path: Path, sims) -> None:
    if not sims:
        return
    cols = ["driver", "plant_seed", *sims[0].behaviour]
    write_csv(path, [{"driver": s.index, "plant_seed": s.plant_seed, **s.behaviour}
                     for s in sims], cols)


def _write_results_csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        write_text(path, "")
        return
    write_csv(path, rows, list(rows[0]))


# --- figures --------------------------------------------------------------------------------

def population_figures(out: Path, rows: list[dict], task) -> list[Path]:
    """success_by_behaviour.png (both arms per behaviour bin, Wilson 95 % bars) and
    hold_errors.png (distributions of the hold errors, the task's hold threshold)."""
    plt = pyplot()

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
    thr = task.thresholds.hold_sideslip_rms_max_rad
    series = [("assisted", "assisted_hold_sideslip_rms_error_rad", "tab:green"),
              ("unassisted", "unassisted_hold_sideslip_rms_error_rad", "tab:red")]
    data = [np.array([r[k] for r in rows if r[k] is not None], dtype=float)
            for _l, k, _c in series]
    top = max([float(d.max()) for d in data if d.size] + [2 * thr])
    bins = np.arange(0.0, top + thr / 4, thr / 4)
    for (label, _k, color), d in zip(series, data, strict=True):
        if d.size:
            ax.hist(d, bins=bins, alpha=0.6, color=color, label=f"{label} (n={d.size})")
    ax.axvline(thr, color="k", ls="--", lw=1, label=f"{task.id} hold threshold")
    ax.set_xlabel("RMS of beta - kappa_beta delta_d over the held requests [rad]")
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

