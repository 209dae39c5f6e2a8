"""What a run is for and when it succeeds: the task seam (dm_control's `Task`, Gymnasium's
registered ids with their thresholds).

A scenario names its task (`[task] name`, default from its kind). The task
- ends a run early when the car is lost (`get_termination`, called every sample by the
  closed loop, drift_testbed.sim.loop);
- measures a finished run (`metrics`: the dict that becomes metrics.json);
- judges it (`verdict`: pass or fail with every criterion, its value, its threshold and
  whether it passed).
Every command (run, matrix, sweep, population, drive, score) and every test reads that
verdict; no other success rule exists.

Ids are versioned, `<name>-v<version>`: a task's default thresholds belong to its
version, so a result that cites `drift-v1` names its rule. A scenario may give its own
thresholds (`[task]` fields); its verdict then lists them under `thresholds_changed`.
"""

from __future__ import annotations

import abc
import dataclasses
import math
import operator
from collections.abc import Callable

from drift_testbed.events import Event, EventKind, Level

# A run "spun out" when the plant's true |beta| passed this while the car moved faster
# than SPIN_MIN_SPEED_MPS: 1 rad (57 deg) is well past any drift the driver can request
# (|beta_ref| = |kappa_beta| * 3 pi = 1.9 rad only at full lock) and past which neither
# the plant cars nor the model recover. The run ends there. Judged on the plant's true
# state, not on the measurement: sensor noise or latency must not make a straight-driving
# car "spin".
SPIN_SIDESLIP_RAD = 1.0
SPIN_MIN_SPEED_MPS = 3.0

_OPS: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le, "<": operator.lt, ">=": operator.ge, "==": operator.eq}


@dataclasses.dataclass(frozen=True)
class Criterion:
    """One line of a verdict.

    | field | meaning |
    | --- | --- |
    | name | what is judged (e.g. hold_sideslip_rms_error_rad) |
    | value | the run's value (None: not measured, e.g. no hold window; that fails) |
    | op, threshold | the rule: value op threshold (`<=`, `<`, `>=`, `==`) |
    | unit | the unit of value and threshold ("-" for counts and flags) |
    | passed | value op threshold (False when value is None) |
    | text | why it failed, one phrase ("" when it passed) |
    """

    name: str
    value: float | None
    op: str
    threshold: float
    unit: str
    passed: bool
    text: str = ""

    @classmethod
    def check(cls, name: str, value, op: str, threshold: float, unit: str,
              missing: str = "not measured") -> Criterion:
        """The criterion `value op threshold`; a None or non-finite value fails with
        `missing` as its text."""
        if value is None or (isinstance(value, float) and not math.isfinite(value)):
            return cls(name, None, op, threshold, unit, False, missing)
        value = float(value)
        ok = _OPS[op](value, threshold)
        shown = f"{value:.3g}" if unit in ("-", "") else f"{value:.3g} {unit}"
        limit = f"{threshold:g}" if unit in ("-", "") else f"{threshold:g} {unit}"
        return cls(name, value, op, threshold, unit, ok,
                   "" if ok else f"{name} {shown}, needs {op} {limit}")

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Verdict:
    """A task's judgement of one run: passed when every criterion passed."""

    task: str  # the versioned id, e.g. "drift-v1"
    criteria: tuple[Criterion, ...]
    thresholds: dict
    thresholds_changed: tuple[str, ...] = ()

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.criteria)

    @property
    def failed(self) -> list[Criterion]:
        return [c for c in self.criteria if not c.passed]

    @property
    def reason(self) -> str:
        """'' if it passed, else the failed criteria's phrases, '; '-joined (each once: a
        spun-out run has no hold for several criteria)."""
        return "; ".join(dict.fromkeys(c.text for c in self.failed))

    def summary(self) -> str:
        """One line: 'drift-v1: pass' or 'drift-v1: FAIL (reason)'."""
        changed = " (own thresholds)" if self.thresholds_changed else ""
        return (f"{self.task}{changed}: pass" if self.passed
                else f"{self.task}{changed}: FAIL ({self.reason})")

    def to_json(self) -> dict:
        return {"task": self.task, "passed": self.passed,
                "failed": [c.name for c in self.failed], "reason": self.reason,
                "criteria": [c.to_json() for c in self.criteria],
                "thresholds": self.thresholds,
                "thresholds_changed": list(self.thresholds_changed)}


def verdict_line(verdict: dict) -> str:
    """A metrics.json verdict in one line: 'verdict drift-v1: pass' or '... FAIL (why)'."""
    own = " (own thresholds)" if verdict.get("thresholds_changed") else ""
    return (f"verdict {verdict['task']}{own}: pass" if verdict["passed"]
            else f"verdict {verdict['task']}{own}: FAIL ({verdict['reason']})")


def verdict_markdown(verdict: dict) -> str:
    """A metrics.json verdict as Markdown: the headline and one row per criterion."""
    head = f"**{verdict['task']}: {'pass' if verdict['passed'] else 'FAIL'}**"
    if verdict.get("thresholds_changed"):
        head += f" (own thresholds: {', '.join(verdict['thresholds_changed'])})"
    lines = [head, "", "| criterion | value | rule | |", "| --- | --- | --- | --- |"]
    for c in verdict["criteria"]:
        unit = "" if c["unit"] in ("-", "") else f" {c['unit']}"
        value = "-" if c["value"] is None else f"{c['value']:.3g}{unit}"
        mark = "ok" if c["passed"] else f"**fail** {c['text']}"
        lines.append(f"| {c['name']} | {value} | {c['op']} {c['threshold']:g}{unit} | {mark} |")
    return "\n".join(lines)


def verdict_of(metrics: dict | None) -> dict | None:
    """The verdict a metrics.json carries (None if it has none)."""
    if not isinstance(metrics, dict):
        return None
    v = metrics.get("verdict")
    return v if isinstance(v, dict) else None


def spin_out(row: dict) -> Event | None:
    """The spun_out event if the plant's true |beta| >= SPIN_SIDESLIP_RAD while moving."""
    beta, speed = row["true_sideslip_rad"], row["true_speed_mps"]
    if abs(beta) >= SPIN_SIDESLIP_RAD and speed > SPIN_MIN_SPEED_MPS:
        return Event(row["time_s"], EventKind.SPUN_OUT, Level.WARN,
                     f"spun out: |beta| = {abs(beta):.2f} rad >= {SPIN_SIDESLIP_RAD} rad "
                     f"at V = {speed:.1f} m/s")
    return None


class Task(abc.ABC):
    """A task instance, built by its TaskSpec: its versioned id (e.g. "drift-v1"), its
    thresholds (the spec's dataclass: the version's defaults or the scenario's [task]
    fields) and the threshold fields the scenario changed from those defaults."""

    def __init__(self, task_id: str, thresholds, thresholds_changed: tuple[str, ...] = ()):
        self.id = task_id
        self.thresholds = thresholds
        self.thresholds_changed = tuple(thresholds_changed)

    def get_termination(self, row: dict) -> Event | None:
        """Called every sample with the loop's row: an Event of kind spun_out ends the run.
        The default: spin_out."""
        return spin_out(row)

    @abc.abstractmethod
    def metrics(self, scenario, result) -> dict:
        """metrics.json of a finished run (result: a drift_testbed.sim.loop.LoopResult);
        it carries the verdict under "verdict" (see `score`)."""

    @abc.abstractmethod
    def criteria(self, metrics: dict) -> list[Criterion]:
        """Every criterion of the task, judged on metrics (as `metrics` returns them)."""

    def verdict(self, metrics: dict) -> Verdict:
        return Verdict(self.id, tuple(self.criteria(metrics)),
                       dataclasses.asdict(self.thresholds), self.thresholds_changed)

    def score(self, scenario, result) -> dict:
        """metrics(...) with its verdict added under "verdict"."""
        m = self.metrics(scenario, result)
        m["task"] = self.id
        m["verdict"] = self.verdict(m).to_json()
        return m


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """A registered task (entry-point group `drift_testbed.tasks`).

    | field | meaning |
    | --- | --- |
    | name | what a scenario's `[task] name` says |
    | version | bumped whenever a default threshold or a criterion changes |
    | thresholds_class | typed dataclass of the thresholds (units in the field names) |
    | task_class | Task subclass, built as task_class(thresholds) |
    | kinds | the scenario kinds it can judge ("drift", "convergence") |
    | description | one line for `drift-testbed list --tasks` |
    """

    name: str
    version: int
    thresholds_class: type
    task_class: type
    kinds: tuple[str, ...] = ("drift",)
    description: str = ""

    @property
    def id(self) -> str:
        return f"{self.name}-v{self.version}"

    def build(self, thresholds=None) -> Task:
        """The task with these thresholds (a thresholds_class instance; None: defaults)."""
        thresholds = self.thresholds_class() if thresholds is None else thresholds
        default = self.thresholds_class()
        changed = tuple(f.name for f in dataclasses.fields(thresholds)
                        if getattr(thresholds, f.name) != getattr(default, f.name))
        return self.task_class(self.id, thresholds, changed)
