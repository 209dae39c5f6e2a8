"""The quiet task (`quiet-v1`): the driver never asks for a drift (a full-throttle launch on
a straight, brisk normal cornering); the controller must stay out of the way.

Measured like a drift run (drift_testbed.tasks.drift: the same metrics.json), judged on:
the run ran to its end, the car did not spin, and the controller never took authority.
"""

from __future__ import annotations

import dataclasses

from controller.validation import check_fields, require_range
from drift_testbed.tasks.api import Criterion
from drift_testbed.tasks.drift import DriftTask, _no_spin, _ran_to_end


@dataclasses.dataclass(frozen=True)
class QuietThresholds:
    """| field | unit | a run passes when |
    | --- | --- | --- |
    | activations_max | - | the controller took authority at most this many times (0) |
    """

    activations_max: int = 0

    def __post_init__(self) -> None:
        check_fields(self)
        require_range(self, "activations_max", 0, 1000)


class QuietTask(DriftTask):
    def criteria(self, metrics: dict) -> list[Criterion]:
        act = metrics.get("activations")
        c = Criterion.check("activations", act, "<=", self.thresholds.activations_max, "-")
        if not c.passed and metrics.get("activated_at_s") is not None:
            c = dataclasses.replace(c, text=f"activated at {metrics['activated_at_s']:.2f} s")
        return [_ran_to_end(metrics), _no_spin(metrics), c]
