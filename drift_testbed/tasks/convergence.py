"""The convergence task (`convergence-v1`, paper Sec. IV-A): the NMPC, on from t = 0 with
fixed references, must bring the car from each initial state to the drift equilibrium.

A run has converged at the first time from which |V - V_ref|, |beta - beta_ref| and
|r - r_eq| stay inside the band until the end of the run; it passes when that time is at
most target_time_s. The scenario passes when every initial state's run passes.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controller.validation import check_fields, require_range
from drift_testbed.tasks.api import Criterion, Task, Verdict

MAX_TARGET_TIME_S = 3600.0


@dataclasses.dataclass(frozen=True)
class ConvergenceThresholds:
    """| field | unit | a run passes when |
    | --- | --- | --- |
    | speed_tol_mps | m/s | |V - V_ref| stays within this ... |
    | sideslip_tol_rad | rad | ... and |beta - beta_ref| within this ... |
    | yaw_rate_tol_radps | rad/s | ... and |r - r_eq| within this ... |
    | target_time_s | s | ... from at most this time on, to the end of the run |
    """

    speed_tol_mps: float = 0.2
    sideslip_tol_rad: float = 0.01
    yaw_rate_tol_radps: float = 0.01
    target_time_s: float = 10.0

    def __post_init__(self) -> None:
        check_fields(self)
        require_range(self, "speed_tol_mps", 0.0, 10.0, low_open=True, unit="m/s")
        require_range(self, "sideslip_tol_rad", 0.0, 1.0, low_open=True, unit="rad")
        require_range(self, "yaw_rate_tol_radps", 0.0, 1.0, low_open=True, unit="rad/s")
        require_range(self, "target_time_s", 0.0, MAX_TARGET_TIME_S, low_open=True, unit="s")


def time_to_converge(t, inside) -> float | None:
    """First time after which `inside` stays true to the end (None if never / not at end)."""
    inside = np.asarray(inside, dtype=bool)
    if inside.size == 0 or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    first = 0 if outside.size == 0 else outside[-1] + 1
    return float(t[first])


class ConvergenceTask(Task):
    def time_to_converge(self, rec, reference: tuple[float, float],
                         yaw_rate_eq_radps: float) -> float | None:
        """When the run (a Recorder) entered the band for good (None if it did not)."""
        th = self.thresholds
        inside = ((np.abs(rec.column("speed_mps") - reference[0]) <= th.speed_tol_mps)
                  & (np.abs(rec.column("sideslip_rad") - reference[1]) <= th.sideslip_tol_rad)
                  & (np.abs(rec.column("yaw_rate_radps") - yaw_rate_eq_radps)
                     <= th.yaw_rate_tol_radps))
        return time_to_converge(rec.column("time_s"), inside)

    def score_run(self, name: str, result, reference, yaw_rate_eq_radps: float) -> dict:
        """One initial state's run (a LoopResult): its time to converge and its own verdict
        (the run ran to its end and converged in time), e.g. for its recording."""
        ok = result.termination.value == "completed"
        ttc = self.time_to_converge(result.recorder, reference, yaw_rate_eq_radps) if ok else None
        rec = result.recorder
        sim = float(rec.column("time_s")[-1]) if rec.rows else 0.0
        m = {"name": name, "termination": result.termination.value, "time_to_converge_s": ttc,
             "sim_duration_s": sim}
        criteria = [Criterion("ran_to_end", float(ok), "==", 1.0, "-", ok,
                              "" if ok else f"ended: {result.termination.value}"),
                    Criterion.check(f"time_to_converge_s[{name}]", ttc, "<=",
                                    self.thresholds.target_time_s, "s", "not converged")]
        m["verdict"] = Verdict(self.id, tuple(criteria), dataclasses.asdict(self.thresholds),
                               self.thresholds_changed).to_json()
        return m

    def metrics(self, scenario, result) -> dict:
        """result: the experiment's metrics dict (drift_testbed.runs.convergence),
        whose runs carry time_to_converge_s and termination; returned as it is."""
        return dict(result)

    def criteria(self, metrics: dict) -> list[Criterion]:
        out = []
        runs = metrics.get("runs") or []
        planned = metrics.get("initial_states", len(runs))
        done = float(len(runs))
        out.append(Criterion.check("runs_finished", done, ">=", float(planned), "-"))
        for r in runs:
            c = Criterion.check(f"time_to_converge_s[{r['name']}]", r.get("time_to_converge_s"),
                                "<=", self.thresholds.target_time_s, "s",
                                r.get("error") or "not converged")
            out.append(c)
        return out
