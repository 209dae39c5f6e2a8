"""The cross-plant table: every drift scenario on every plant, judged by one rule.

A drift cell passes when the controller activates within ACTIVATION_DELAY_MAX_S of the
driver's full throttle, the car does not spin out, the hold sideslip RMS error is at
most HOLD_MAX_RAD, and authority is handed back to the driver before the run ends. A
"quiet" scenario (the driver never asks for a drift: straight full throttle, normal
cornering) passes when the controller never activates. Runs go through the sweep
engine (sweep.execute.execute_run), on local worker processes.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

from controller.errors import ConfigError
from drift_testbed.config import read_text_file
from drift_testbed.outputs import write_json
from drift_testbed.scenario import load, resolve

DRIFT_SCENARIOS = ("paper-drift", "paper-drift-right", "paper-drift-deep")
QUIET_SCENARIOS = ("straight-full-throttle", "normal-cornering")
ACTIVATION_DELAY_MAX_S = 0.3
HOLD_MAX_RAD = 0.05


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
        nmpc = m.get("nmpc") or {}
        return {"scenario": self.scenario, "plant": self.plant, "passed": self.passed,
                "reasons": "; ".join(self.reasons), "activated_at_s": m.get("activated_at_s"),
                "spun_out": m.get("spun_out"),
                "hold_sideslip_rms_error_rad": m.get("hold_sideslip_rms_error_rad"),
                "deactivated_at_s": m.get("deactivated_at_s"),
                "qp_failures": nmpc.get("qp_failures"), "termination": m.get("termination"),
                "error": self.error}


def full_throttle_time(scenario) -> float | None:
    """The first time the driver's pedal table reaches full throttle (None if never)."""
    full = scenario.supervisor.full_throttle_pct
    for t, p in zip(scenario.driver.throttle_time_s, scenario.driver.throttle_pct,
                    strict=True):
        if p >= full:
            return float(t)
    return None


def judge(scenario, metrics: dict) -> tuple[bool, list[str]]:
    """(passed, reasons it failed) for one run's metrics."""
    reasons = []
    if metrics.get("termination") not in ("completed", "spun_out"):
        reasons.append(f"ended: {metrics.get('termination')}")
    if scenario.name in QUIET_SCENARIOS:
        if metrics.get("activations"):
            reasons.append(f"activated at {metrics['activated_at_s']:.2f} s")
        return not reasons, reasons
    t_full = full_throttle_time(scenario)
    act = metrics.get("activated_at_s")
    if act is None:
        reasons.append("not activated")
    elif t_full is not None and not act - t_full <= ACTIVATION_DELAY_MAX_S:
        reasons.append(f"activated {act - t_full:.2f} s after full throttle")
    if metrics.get("spun_out"):
        reasons.append("spun out")
    hold = metrics.get("hold_sideslip_rms_error_rad")
    if hold is None:
        reasons.append("no hold scored")
    elif hold > HOLD_MAX_RAD:
        reasons.append(f"hold beta RMS {hold:.3f} rad")
    if metrics.get("deactivated_at_s") is None:
        reasons.append("not handed back")
    return not reasons, reasons


def run_matrix(scenarios: list[str], plants: list[str], out: Path, *,
               overrides: list[str] | None = None, workers: int = 1,
               progress=None) -> list[Cell]:
    from drift_testbed.sweep.execute import local_results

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
                          "overrides": overrides, "plant": plant, "plots": True,
                          "record": False})
    cells: list[Cell] = []
    for res in local_results(tasks, max(1, min(workers, len(tasks)))):
        sc = meta[res["run_id"]]
        plant = res["run_id"].split("/", 1)[1]
        folder = out / sc.name / plant
        folder.mkdir(parents=True, exist_ok=True)
        for fname, blob in res.get("files", {}).items():
            (folder / fname).write_bytes(blob)
        m = res.get("metrics")
        if m is None:
            err = res.get("error") or res.get("lost") or "interrupted"
            cells.append(Cell(sc.name, plant, False, ("error",), None, err))
        else:
            ok, why = judge(sc, m)
            cells.append(Cell(sc.name, plant, ok, tuple(why), m))
        if progress is not None:
            progress(len(cells) / len(tasks), f"{sc.name} on {plant}")
    cells.sort(key=lambda c: order.get((c.scenario, c.plant), 0))
    write_matrix(out, cells)
    return cells


def markdown_table(cells: list[Cell]) -> str:
    lines = ["| scenario | plant | passed | activated | spun out | hold beta RMS | "
             "handed back | QP failures |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for c in cells:
        r = c.row()

        def f(v, fmt="{:.2f} s"):
            return "-" if v is None else fmt.format(v)

        verdict = "yes" if c.passed else f"**no** ({r['reasons']})"
        lines.append(f"| {c.scenario} | {c.plant} | {verdict} | {f(r['activated_at_s'])} | "
                     f"{'-' if r['spun_out'] is None else ('yes' if r['spun_out'] else 'no')} | "
                     f"{f(r['hold_sideslip_rms_error_rad'], '{:.3f} rad')} | "
                     f"{f(r['deactivated_at_s'])} | "
                     f"{'-' if r['qp_failures'] is None else r['qp_failures']} |")
    return "\n".join(lines)


def write_matrix(out: Path, cells: list[Cell]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    rows = [c.row() for c in cells]
    with open(out / "matrix.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["scenario"])
        w.writeheader()
        for r in rows:
            w.writerow({k: "" if v is None else v for k, v in r.items()})
    write_json(out / "matrix.json", {
        "rule": {"activation_within_s": ACTIVATION_DELAY_MAX_S, "hold_max_rad": HOLD_MAX_RAD,
                 "quiet_scenarios": list(QUIET_SCENARIOS)},
        "passed": sum(c.passed for c in cells), "cells": len(cells), "rows": rows})
    (out / "matrix.md").write_text(markdown_table(cells) + "\n")
