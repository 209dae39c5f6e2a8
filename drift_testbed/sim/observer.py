"""Hooks through which a closed-loop run reports what happens (e.g. to Rerun).

The loop (drift_testbed.sim.loop) calls these at the controller rate; an
observer that is not given costs nothing. Observers must not change the run.
"""

from __future__ import annotations

import dataclasses
import sys


@dataclasses.dataclass(frozen=True)
class RunInfo:
    """What an observer may want to know about the run it observes."""

    name: str  # scenario name (and run name for multi-run kinds)
    sample_time_s: float
    plant: str = ""  # the plant's label, e.g. "mujoco:rwd_car"
    controller: str = ""


class RunObserver:
    """Base class: every hook is a no-op."""

    def on_start(self, info: RunInfo, plant) -> None:
        """Once, after the plant is reset; `plant` is a drift_testbed.plants.Plant."""

    def on_step(self, row: dict, plant, control) -> None:
        """Every controller sample.

        row: the values written to timeseries.csv for this sample (LOOP_COLUMNS of
             drift_testbed.sim.loop plus the controller's columns; NaN where not
             applicable), a read-only Mapping of column name to float (from the loop a
             drift_testbed.sim.recorder.RowView, which may be kept: it does not change);
        control: the controller's drift_testbed.controllers.ControlOutput (mode, plan
             (nodes, 5) [V, beta, r, delta_c, tau_c] with plan_times_s, or None).
        """

    def on_event(self, event) -> None:
        """A drift_testbed.events.Event: activation, deactivation, QP failures, the
        run's end by spin-out, plant stop, abort or interruption."""

    def on_result(self, metrics: dict) -> None:
        """Once after the last sample, before on_end, when the run was scored: its
        metrics.json (with the task's verdict), for observers that show it."""

    def on_end(self) -> None:
        """Once at the end (also after an interruption or an error)."""


class ObserverGroup(RunObserver):
    """Several observers in one: every hook is passed to each, in order (None skipped)."""

    def __init__(self, *observers: RunObserver | None):
        self.observers = [o for o in observers if o is not None]

    def on_start(self, info: RunInfo, plant) -> None:
        for o in self.observers:
            o.on_start(info, plant)

    def on_step(self, row: dict, plant, control) -> None:
        for o in self.observers:
            o.on_step(row, plant, control)

    def on_event(self, event) -> None:
        for o in self.observers:
            o.on_event(event)

    def on_result(self, metrics: dict) -> None:
        for o in self.observers:
            o.on_result(metrics)

    def on_end(self) -> None:
        # every observer gets to close (a viewer window, a recording) even if one fails
        for o in self.observers:
            try:
                o.on_end()
            except Exception as exc:  # noqa: BLE001 - one closing observer must not hide others
                print(f"warning: {type(o).__name__} did not close: {exc}", file=sys.stderr)
