"""The cross-plant table: scenarios x plants, each cell judged by its scenario's task
verdict (drift_testbed.tasks: `drift-v1` for the drift scenarios, `quiet-v1` for the
quiet ones). Runs go through the sweep engine (sweep.execute.execute_run), on local worker
processes.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from controller.errors import ConfigError
from drift_testbed.config import read_text_file
from drift_testbed.folder_lock import lock_output_folder
from drift_testbed.outputs import OutputError, write_csv_rows, write_json, write_text
from drift_testbed.run_folder import write_run_folder
from drift_testbed.scenario import load, resolve
from drift_testbed.sweep.execute import local_results
from drift_testbed.tasks.api import verdict_of
from drift_testbed.tasks.drift import metrics_row

# the matrix's default suite: the paper's drift and its mirror and deeper request, the
# road changes, the drift transition, and the two scenarios where nobody asks for a drift
NOMINAL_SCENARIOS = ("paper-drift", "paper-drift-right", "paper-drift-deep")
ROAD_SCENARIOS = ("paper-drift-wet", "paper-drift-friction-drop", "paper-drift-friction-rise",
                  "drift-transition")
QUIET_SCENARIOS = ("straight-full-throttle", "normal-cornering")
DEFAULT_SCENARIOS = NOMINAL_SCENARIOS + ROAD_SCENARIOS + QUIET_SCENARIOS


@dataclasses.dataclass(frozen=True)
class Cell:
    scenario: str
    plant: str
    passed: bool
    reasons: tuple[str, ...]
    metrics: dict | None
    error: str = ""

    def row(self) -> dict:
        m = self.metrics or {}
        v = verdict_of(m) or {}
        return {"scenario": self.scenario, "plant": self.plant, "task": v.get("task"),
                "passed": self.passed, "reasons": "; ".join(self.reasons),
                "failed_criteria": ";".join(v.get("failed", [])),
                "termination": m.get("termination"), **metrics_row(m), "error": self.error}


def cell_of(scenario: str, plant: str, metrics: dict | None, error: str = "") -> Cell:
    """A matrix cell from a run's metrics.json (None: the run errored or was lost)."""
    verdict = verdict_of(metrics)
    if verdict is None:
        return Cell(scenario, plant, False, ("error",), metrics, error or "no verdict")
    return Cell(scenario, plant, bool(verdict["passed"]),
                tuple(c["text"] for c in verdict["criteria"] if not c["passed"]), metrics)


def run_matrix(scenarios: list[str], plants: list[str], out: Path, *,
               overrides: list[str] | None = None, workers: int = 1,
               plots: bool = False, progress=None) -> list[Cell]:
    """Every scenario on every plant, judged; each cell's run files (its figures only
    with plots=True) under out/<scenario>/<plant>/."""
    overrides = list(overrides or [])
    tasks, meta, order = [], {}, {}
    for name in scenarios:
        path = resolve(name)
        source = str(path)
        text = read_text_file(path, "scenario file")
        for plant in plants:
            # validates every cell before any work (bad --set or plant: one line)
            sc = load(source, overrides, plant=plant)
            if sc.kind != "drift":
                raise ConfigError(f"--scenarios {name}: kind {sc.kind!r}; the matrix judges "
                                  "drift scenarios (kind = 'drift')")
            order[(sc.name, plant)] = len(order)
            run_id = f"{sc.name}/{plant}"
            meta[run_id] = sc
            tasks.append({"run_id": run_id, "scenario_text": text, "scenario_source": source,
                          "overrides": overrides, "plant": plant, "plots": plots,
                          "record": False})
    with lock_output_folder(out, "matrix"):  # one writer per folder, to the end
        cells = _run_cells(out, tasks, meta, workers, progress)
        cells.sort(key=lambda c: order.get((c.scenario, c.plant), 0))
        write_matrix(out, cells)
    return cells


def _run_cells(out: Path, tasks: list[dict], meta: dict, workers: int, progress) -> list[Cell]:
    cells: list[Cell] = []
    for res in local_results(tasks, max(1, min(workers, len(tasks)))):
        sc = meta[res["run_id"]]
        plant = res["run_id"].split("/", 1)[1]
        if res.get("files"):
            # each cell a complete run folder (drift_testbed.run_folder), replaced whole
            m = res.get("metrics") or {}
            try:
                write_run_folder(out / sc.name / plant, res["files"], kind="drift",
                                 termination=m.get("termination"))
            except OutputError as exc:
                raise exc.with_kept(f"{len(cells)} of {len(tasks)} cells' run folders in "
                                    f"{out} (no matrix table)") from None
        err = res.get("error") or res.get("lost") or ("interrupted" if res.get("interrupted")
                                                      else "")
        cells.append(cell_of(sc.name, plant, res.get("metrics"), err))
        if progress is not None:
            progress(len(cells) / len(tasks), f"{sc.name} on {plant}")
    return cells


def markdown_table(cells: list[Cell]) -> str:
    """The matrix as Markdown: verdict, the hold, the steadiness and initiation numbers."""
    lines = ["| scenario | plant | task | passed | hold beta RMS | throttle spread | "
             "wheel spread | beta overshoot | settling | handed back | QP failures |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]

    def f(v, fmt):
        return "-" if v is None else fmt.format(v)

    for c in cells:
        r = c.row()
        verdict = "yes" if c.passed else f"**no** ({r['reasons']})"
        lines.append(f"| {c.scenario} | {c.plant} | {r['task'] or '-'} | {verdict} | "
                     f"{f(r['hold_sideslip_rms_error_rad'], '{:.3f} rad')} | "
                     f"{f(r['throttle_spread_max_pct'], '{:.0f} %')} | "
                     f"{f(r['steer_spread_max_rad'], '{:.2f} rad')} | "
                     f"{f(r['sideslip_overshoot_rad'], '{:.3f} rad')} | "
                     f"{f(r['settling_time_s'], '{:.2f} s')} | "
                     f"{f(r['deactivated_at_s'], '{:.2f} s')} | "
                     f"{f(r['qp_failures'], '{}')} |")
    return "\n".join(lines)


def write_matrix(out: Path, cells: list[Cell]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    rows = [c.row() for c in cells]
    write_csv_rows(out / "matrix.csv", rows, list(rows[0]) if rows else ["scenario"])
    tasks = {}
    for c in cells:
        v = verdict_of(c.metrics)
        if v is not None:
            tasks[v["task"]] = v["thresholds"]
    write_json(out / "matrix.json", {
        "tasks": tasks, "passed": sum(c.passed for c in cells), "cells": len(cells),
        "rows": rows})
    write_text(out / "matrix.md", markdown_table(cells) + "\n")
