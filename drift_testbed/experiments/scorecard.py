"""`drift-testbed score`: the standard suite for any registered controller, judged by the one
verdict (drift_testbed.tasks), counted per plant.

Studies (each run a sweep run on the sweep engine, stored in DIR/runs/<id>/, so that an
interrupted score resumes and a Dask cluster can run it):
- matrix: the drift, road-change, transition and quiet scenarios on every plant;
- low friction: paper-drift on a road of mu x 0.5;
- envelope: paper-drift on a friction x mass grid;
- Monte-Carlo: paper-drift with every perturbation a plant supports, drawn (sweep
  --vary all), optionally with the oracle's mismatch attribution (--oracle);
- population: simulated drivers on paper-drift (MuJoCo unless another plant is asked for),
  with the controller and without assistance;
- timing: the controller's per-sample compute time over the matrix runs.
Writes scorecard.json, scorecard.md and scorecard.png.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from controller.errors import ConfigError
from drift_testbed.controllers.registry import get_controller_spec
from drift_testbed.drivers.population import DriverModel
from drift_testbed.experiments.matrix import DEFAULT_SCENARIOS, ROAD_SCENARIOS, cell_of
from drift_testbed.experiments.population import (
    collect_driver_rows,
    plan_population,
    summarise_population,
)
from drift_testbed.folder_lock import lock_output_folder
from drift_testbed.outputs import write_json, write_text
from drift_testbed.plants.registry import get_plant_spec
from drift_testbed.scenario import resolve
from drift_testbed.stats import wilson_interval
from drift_testbed.sweep import oracle as oracle_mod
from drift_testbed.sweep.execute import build_scenario, plan_scenario, run_task
from drift_testbed.sweep.plan import RunPlan, Vary, plan_runs, run_id_of
from drift_testbed.sweep.run import execute_tasks
from drift_testbed.sweep.store import collect_rows, read_stored_run, scan_store
from drift_testbed.tasks.api import verdict_of
from drift_testbed.viz import pyplot

BASE_SCENARIO = "paper-drift"
POPULATION_PLANT = "mujoco"  # the population drives the car drivers are modelled on


@dataclasses.dataclass(frozen=True)
class Suite:
    """What a score runs (per plant unless said).

    | field | meaning |
    | --- | --- |
    | matrix_scenarios | scenarios of the matrix, each judged by its own task |
    | low_friction_scale | paper-drift on a road of mu x this (0: no such study) |
    | envelope_friction, envelope_mass | the friction x mass grid of paper-drift |
    | monte_carlo_samples, monte_carlo_seed | draws of `--vary all` and their seed |
    | population_drivers, population_seed | simulated drivers on POPULATION_PLANT |
    """

    name: str
    matrix_scenarios: tuple[str, ...]
    low_friction_scale: float
    envelope_friction: tuple[float, ...]
    envelope_mass: tuple[float, ...]
    monte_carlo_samples: int
    monte_carlo_seed: int
    population_drivers: int
    population_seed: int


# The full suite: the README's scorecards (580 runs and the oracle's, ~45 min on 2 cores
# for four plants; docs/results/scorecards.md).
FULL = Suite("full", DEFAULT_SCENARIOS, 0.5, (0.7, 0.8, 0.9, 1.0, 1.1),
             (0.8, 0.9, 1.0, 1.1, 1.2), 60, 1, 100, 1)
# --quick: one of each kind of study, within 5 min on 2 cores for the four built-in plants
QUICK = Suite("quick", ("paper-drift", "paper-drift-friction-drop", "drift-transition",
                        "straight-full-throttle"), 0.5, (0.8, 1.1), (1.2,), 3, 1, 3, 1)
SUITES = {s.name: s for s in (FULL, QUICK)}


@dataclasses.dataclass
class Study:
    """One study's runs: name, plant, plans, and what to make of their rows."""

    name: str
    plant: str
    scenario: str
    plans: list[RunPlan]
    text: str
    source: str
    extra: dict = dataclasses.field(default_factory=dict)


def _study(name: str, plant: str, scenario: str, overrides_list: list[list[str]],
           params_list: list[dict], base: list[str]) -> Study:
    path = resolve(scenario)
    text = path.read_text()
    plans = []
    for i, (ov, params) in enumerate(zip(overrides_list, params_list, strict=True)):
        full = [*base, *ov]
        plans.append(RunPlan(i, run_id_of(i, text, full, plant, f"{name}-{scenario}"), 0,
                             params, tuple(full)))
    return Study(name, plant, scenario, plans, text, str(path))


def plan_score(controller: str, plants: list[str], suite: Suite,
               base_overrides: list[str]) -> list[Study]:
    """Every study of the suite for the controller on the plants (names checked here)."""
    try:
        get_controller_spec(controller)
    except ConfigError as exc:
        raise ConfigError(f"--controller: {exc}") from None
    check_plants(plants)
    base = [*base_overrides, f"controller={json.dumps(controller)}"]
    studies: list[Study] = []
    for plant in plants:
        for sc in suite.matrix_scenarios:
            studies.append(_study("matrix", plant, sc, [[]], [{}], base))
        spec = get_plant_spec(plant)
        supported = spec.supported_perturbations()
        if suite.low_friction_scale and "friction" in supported:
            studies.append(_study("low_friction", plant, BASE_SCENARIO,
                                  [supported["friction"].overrides(suite.low_friction_scale)],
                                  [{"friction": suite.low_friction_scale}], base))
        if {"friction", "mass"} <= set(supported):
            grid = [(f, m) for f in suite.envelope_friction for m in suite.envelope_mass]
            studies.append(_study(
                "envelope", plant, BASE_SCENARIO,
                [supported["friction"].overrides(f) + supported["mass"].overrides(m)
                 for f, m in grid], [{"friction": f, "mass": m} for f, m in grid], base))
        if suite.monte_carlo_samples:
            path = resolve(BASE_SCENARIO)
            text = path.read_text()
            nominal = build_scenario(text, str(path), base, plant)
            plans = plan_runs(text, spec, [Vary("all", "all")], base,
                              suite.monte_carlo_samples, suite.monte_carlo_seed, nominal.seed)
            studies.append(Study("monte_carlo", plant, BASE_SCENARIO, plans, text, str(path)))
    # the population compares the controller with the driver alone: a controller that does
    # not assist has nothing to compare
    if suite.population_drivers and get_controller_spec(controller).assists:
        plant = POPULATION_PLANT if POPULATION_PLANT in plants else plants[0]
        path = resolve(BASE_SCENARIO)
        text = path.read_text()
        _nom, sims, plans = plan_population(text, str(path), suite.population_drivers,
                                            suite.population_seed, DriverModel(), base, plant)
        studies.append(Study("population", plant, BASE_SCENARIO, plans, text, str(path),
                             {"sims": sims}))
    return studies


def _tasks(study: Study, done) -> list[dict]:
    return [run_task(p, study.text, study.source, study.plant, keep=["metrics.json"])
            for p in study.plans if not done(p.run_id)]


def run_score(controller: str, plants: list[str], out: Path, *, suite: Suite = FULL,
              base_overrides: list[str] | None = None, oracle: bool = False,
              workers: int | None = None, scheduler: str | None = None,
              progress: Callable[[float, str], None] | None = None) -> dict:
    """Plan, check every run's scenario, execute what is not stored yet, then score."""
    base = list(base_overrides or [])
    studies = plan_score(controller, plants, suite, base)
    for st in studies:  # every run's scenario checked before any work (one line, exit 2)
        for p in st.plans:
            plan_scenario(p, st.text, st.source, st.plant)
    with lock_output_folder(out, "score"):  # one writer per folder, to the end
        return _run_score(controller, plants, out, studies, suite=suite, base=base,
                          oracle=oracle, workers=workers, scheduler=scheduler,
                          progress=progress)


def _run_score(controller: str, plants: list[str], out: Path, studies: list[Study], *,
               suite: Suite, base: list[str], oracle: bool, workers, scheduler,
               progress) -> dict:
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    # a stored run is reused only whole (sweep.store): a damaged one is rerun, and said
    scan = scan_store(runs_dir, [p for st in studies for p in st.plans], "score")
    if scan.damaged:
        print(f"drift-testbed score: {scan.damaged_text()}", file=sys.stderr)

    def done(run_id: str) -> bool:  # the oracle's runs are not in the first scan
        return run_id in scan.reusable or _stored(out, run_id) is not None

    by_id = {p.run_id: p for st in studies for p in st.plans}
    tasks = [t for st in studies for t in _tasks(st, done)]
    total = len(by_id)
    finished = total - len(tasks)

    def stored(_res: dict) -> None:
        nonlocal finished
        finished += 1
        if progress is not None:
            progress(finished / max(total, 1), f"{finished}/{total} runs")

    lost, interrupted = execute_tasks(tasks, by_id, runs_dir, workers=workers,
                                      scheduler=scheduler, on_stored=stored)
    attribution = {}
    if oracle and not interrupted:
        # every plant's oracle runs in one pass, so the workers stay busy
        told = {}
        for st in studies:
            if st.name == "monte_carlo":
                nominal = build_scenario(st.text, st.source, base, st.plant)
                told[st.plant] = (st, oracle_mod.oracle_plans(
                    st.plans, collect_rows(out, st.plans), st.text,
                    get_plant_spec(st.plant), nominal.vehicle))
        oracle_tasks = [t for st, plans in told.values()
                        for t in _tasks(dataclasses.replace(st, plans=plans), done)]
        n_oracle, oracle_done = len(oracle_tasks), 0

        def oracle_stored(_res: dict) -> None:
            nonlocal oracle_done
            oracle_done += 1
            if progress is not None:
                progress(oracle_done / max(n_oracle, 1),
                         f"oracle {oracle_done}/{n_oracle} failed draws told the truth")

        more_lost, interrupted = execute_tasks(
            oracle_tasks, {p.run_id: p for _st, plans in told.values() for p in plans},
            runs_dir, workers=workers, scheduler=scheduler, on_stored=oracle_stored)
        lost += more_lost
        for plant, (st, plans) in told.items():
            rows = collect_rows(out, st.plans)
            oracle_mod.attribute(rows, st.plans, plans, collect_rows(out, plans))
            attribution[plant] = oracle_mod.summary(rows)
    card = scorecard(controller, suite, plants, studies, out, attribution)
    card["runs"] = {"planned": total, "reused": total - len(tasks),
                    "finished": finished,
                    "damaged_rerun": len(scan.damaged)}
    card["lost_runs"] = lost
    card["interrupted"] = interrupted
    write_scorecard(out, card)
    return card


def _rate(flags) -> dict:
    flags = [bool(f) for f in flags]
    k, n = sum(flags), len(flags)
    lo, hi = wilson_interval(k, n)
    return {"passed": k, "runs": n, "rate": k / n if n else None,
            "ci95": None if lo is None else [lo, hi]}


def scorecard(controller: str, suite: Suite, plants: list[str], studies: list[Study],
              out: Path, attribution: dict) -> dict:
    """The scorecard from the stored runs: per study and plant, the verdict counts."""
    card: dict = {"controller": controller, "suite": suite.name, "plants": plants,
                  "suite_definition": dataclasses.asdict(suite), "tasks": {},
                  "studies": {}}
    for st in studies:
        rows = collect_rows(out, st.plans)
        entry = card["studies"].setdefault(st.name, {})
        if st.name == "population":
            drivers = collect_driver_rows(out / "runs", st.extra["sims"], st.plans)
            nominal = build_scenario(st.text, st.source, [], st.plant)
            s = summarise_population(drivers, nominal, len(st.extra["sims"]),
                                     suite.population_seed, DriverModel())
            entry[st.plant] = {"passed": s["assisted_successes"],
                               "runs": s["drivers_finished"],
                               "rate": s["assisted_success_rate"],
                               "ci95": s["assisted_success_ci95"],
                               "unassisted_rate": s["unassisted_success_rate"],
                               "failed_criteria": s["failed_criteria"]["assisted"]}
            continue
        metrics = [_metrics(out, p.run_id) for p in st.plans]
        for m in metrics:
            v = verdict_of(m)
            if v is not None:
                card["tasks"][v["task"]] = v["thresholds"]
        if st.name == "matrix":
            per = entry.setdefault(st.plant, {"passed": 0, "runs": 0, "cells": []})
            if metrics[0] is None:
                continue  # not run (an interrupted score): no result, not a failure
            c = cell_of(st.scenario, st.plant, metrics[0])
            per["runs"] += 1
            per["passed"] += c.passed
            per["cells"].append({"scenario": st.scenario, "passed": c.passed,
                                 "failed": list((verdict_of(metrics[0]) or {}).get(
                                     "failed", ["error"]))})
            continue
        rate = _rate(r["success"] for r in rows)
        failed: dict[str, int] = {}
        for r in rows:
            for k in (r.get("failed_criteria") or "").split(";"):
                if k and not r["success"]:
                    failed[k] = failed.get(k, 0) + 1
        entry[st.plant] = {**rate, "failed_criteria": failed}
        if st.name == "envelope":
            entry[st.plant]["grid"] = [{**p.params, "passed": r["success"]}
                                       for p, r in zip(st.plans, rows, strict=False)]
        if st.name == "monte_carlo" and st.plant in attribution:
            entry[st.plant]["attribution"] = attribution[st.plant]
    road = card["studies"].get("matrix", {})
    for per in road.values():
        cells = [c for c in per["cells"] if c["scenario"] in ROAD_SCENARIOS]
        per["road_changes"] = {"passed": sum(c["passed"] for c in cells), "runs": len(cells)}
    card["timing"] = _timing(out, studies)
    card["verdict_counts"] = {
        plant: {"passed": sum(e[plant]["passed"] for e in card["studies"].values()
                              if plant in e),
                "runs": sum(e[plant]["runs"] for e in card["studies"].values() if plant in e)}
        for plant in plants}
    return card


def _stored(out: Path, run_id: str):
    """The stored run (sweep.store.read_stored_run), None if absent or damaged."""
    try:
        return read_stored_run(out / "runs" / run_id, "score")
    except ConfigError:
        return None


def _metrics(out: Path, run_id: str) -> dict | None:
    stored = _stored(out, run_id)
    return None if stored is None else stored.metrics


def _timing(out: Path, studies: list[Study]) -> dict:
    """The controller's compute time per sample over each plant's matrix runs (the
    `solve_time_ms` every controller reports, NaN where it computed nothing)."""
    out_t = {}
    for st in studies:
        if st.name != "matrix":
            continue
        m = _metrics(out, st.plans[0].run_id)
        nmpc = (m or {}).get("nmpc") or {}
        t = nmpc.get("solve_time_ms") or {}
        if t.get("median") is None:
            continue
        slot = out_t.setdefault(st.plant, {"median_ms": [], "p99_ms": [], "max_ms": []})
        slot["median_ms"].append(t["median"])
        slot["p99_ms"].append(t["p99"])
        slot["max_ms"].append(t["max"])
    return {plant: {"median_ms": float(np.median(v["median_ms"])),
                    "p99_ms": float(np.max(v["p99_ms"])), "max_ms": float(np.max(v["max_ms"]))}
            for plant, v in out_t.items()}


STUDY_TITLES = {"matrix": "matrix (drift, road, transition, quiet)",
                "low_friction": "paper-drift on mu x {scale:g}",
                "envelope": "friction x mass envelope", "monte_carlo": "Monte-Carlo (vary all)",
                "population": "simulated drivers"}


def _interrupted_lines(card: dict) -> list[str]:
    """An interrupted score's card counts only the runs that finished, and says so."""
    if not card.get("interrupted"):
        return []
    runs = card.get("runs") or {}
    return ["", f"**Interrupted**: {runs.get('finished', '?')} of {runs.get('planned', '?')} "
                "planned runs finished and only those are counted; run the same command "
                "again to finish it."]


def markdown(card: dict) -> str:
    plants = card["plants"]
    scale = card["suite_definition"]["low_friction_scale"]
    lines = [f"Scorecard of controller `{card['controller']}` ({card['suite']} suite; "
             f"tasks {', '.join(sorted(card['tasks']))}): runs that pass their verdict",
             *_interrupted_lines(card),
             "", "| study | " + " | ".join(plants) + " |",
             "| --- |" + " --- |" * len(plants)]

    def cell(e):
        if e is None:
            return "-"
        text = f"{e['passed']}/{e['runs']}"
        a = e.get("attribution")
        if a:
            # the oracle re-runs only the failed draws: what it holds is those passes plus
            # every draw the controller passed itself (what a share of the oracle's reads)
            held = e["passed"] + a["mismatch"]
            text += f" ({a['mismatch']} mismatch, {a['structural']} structural"
            text += f"; {e['passed']} of the {held} held with the oracle)" if held else ")"
        return text

    for name, entry in card["studies"].items():
        title = STUDY_TITLES.get(name, name).format(scale=scale)
        lines.append(f"| {title} | " + " | ".join(cell(entry.get(p)) for p in plants) + " |")
        if name == "matrix":
            lines.append("| of which road changes and transition | " + " | ".join(
                cell(entry[p].get("road_changes")) if p in entry else "-" for p in plants)
                + " |")
    lines.append("| all runs | " + " | ".join(cell(card["verdict_counts"].get(p))
                                             for p in plants) + " |")
    timing = card.get("timing") or {}
    lines.append("| compute per sample, median / max (ms) | " + " | ".join(
        f"{timing[p]['median_ms']:.3f} / {timing[p]['max_ms']:.2f}" if p in timing else "-"
        for p in plants) + " |")
    failing = []
    for p in plants:
        for c in card["studies"].get("matrix", {}).get(p, {}).get("cells", []):
            if not c["passed"]:
                failing.append(f"{c['scenario']} on {p}: {', '.join(c['failed'])}")
    if failing:
        lines += ["", "Matrix cells that fail, and on what:", ""] + [f"- {f}" for f in failing]
    return "\n".join(lines)


def figure(card: dict, path: Path) -> None:
    """scorecard.png: the share of runs passing, per study (rows) and plant (columns)."""
    plt = pyplot()

    plants = card["plants"]
    names = list(card["studies"])
    grid = np.full((len(names), len(plants)), np.nan)
    labels = [["-"] * len(plants) for _ in names]
    for i, n in enumerate(names):
        for j, p in enumerate(plants):
            e = card["studies"][n].get(p)
            if e and e["runs"]:
                grid[i, j] = e["passed"] / e["runs"]
                labels[i][j] = f"{e['passed']}/{e['runs']}"
    fig, ax = plt.subplots(figsize=(max(6.5, 3.2 + 1.4 * len(plants)), 1.2 + 0.6 * len(names)))
    im = ax.imshow(grid, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    for i in range(len(names)):
        for j in range(len(plants)):
            ax.text(j, i, labels[i][j], ha="center", va="center", fontsize=9)
    scale = card["suite_definition"]["low_friction_scale"]
    ax.set_yticks(range(len(names)), [STUDY_TITLES.get(n, n).format(scale=scale)
                                      for n in names], fontsize=8)
    ax.set_xticks(range(len(plants)), plants, fontsize=8)
    fig.colorbar(im, ax=ax, label="share passing")
    ax.set_title(f"controller {card['controller']}: {card['suite']} suite "
                 f"({', '.join(sorted(card['tasks']))})", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_scorecard(out: Path, card: dict) -> None:
    write_json(out / "scorecard.json", card)
    write_text(out / "scorecard.md", markdown(card) + "\n")
    if card["studies"]:
        figure(card, out / "scorecard.png")


def check_plants(plants: list[str]) -> list[str]:
    """Every plant name checked before any work (one line naming the first unknown)."""
    for p in plants:
        try:
            get_plant_spec(p)
        except ConfigError as exc:
            raise ConfigError(f"--plants: {exc}") from None
    return plants

