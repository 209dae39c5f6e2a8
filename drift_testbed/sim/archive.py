"""What a replay needs beyond timeseries.csv: the NMPC's plans and the tyres' state.

StateArchive is an observer (drift_testbed.sim.observer) that keeps, every `every`-th
controller sample (the Rerun scene rate by default), the controller's predicted plan
and the plant's WheelData. drift_testbed.runs.drift writes them into states.npz
(`arrays()`), and drift_testbed.viz.rerun.replay draws them back. It only reads the
plant (WheelData comes from a private copy of the state in the MuJoCo plant), so the run
is unchanged.

states.npz keys (all optional; absent when the run had no plan or no wheel data):

| key | shape | meaning |
| --- | --- | --- |
| archive_every | () | samples between archived samples |
| plan_sample | (m,) | controller sample index of each archived plan |
| plan | (m, nodes, 5) float32 | predicted [V, beta, r, delta_c, tau_c] |
| plan_times_s | (m, nodes) float32 | time of each node from the sample |
| wheel_sample | (k,) | controller sample index of each wheel row |
| wheel_names, wheel_axles | (w,) str | WheelData.names, .axles |
| wheel_<field> | (k, w) float32 (in_contact: bool) | the WheelData fields |
"""

from __future__ import annotations

import numpy as np

from drift_testbed.sim.observer import RunObserver

WHEEL_FIELDS = ("slip_ratio", "slip_angle_rad", "normal_load_n", "longitudinal_force_n",
                "lateral_force_n", "in_contact")
DEFAULT_EVERY = 4  # the Rerun scene rate (viz.rerun.common.DEFAULT_SCENE_EVERY)


class StateArchive(RunObserver):
    def __init__(self, every: int = DEFAULT_EVERY):
        self.every = max(1, int(every))
        self._k = 0
        self._wheels = False
        self.wheel_names: tuple[str, ...] = ()
        self.wheel_axles: tuple[str, ...] = ()
        self.plan_sample: list[int] = []
        self.plans: list[np.ndarray] = []
        self.plan_times: list[np.ndarray] = []
        self.wheel_sample: list[int] = []
        # the plant's WheelData as given (wheel_data() returns fresh arrays), stacked once
        # in arrays(): no per-field conversion per archived sample
        self.wheel_rows: list = []

    def on_start(self, info, plant) -> None:
        self._wheels = bool(plant.capabilities.wheel_data)
        if self._wheels:
            w = plant.wheel_data()
            self.wheel_names, self.wheel_axles = tuple(w.names), tuple(w.axles)

    def on_step(self, row: dict, plant, control) -> None:
        k = self._k
        self._k += 1
        if k % self.every:
            return
        plan = getattr(control, "plan", None)
        if plan is not None:
            plan = np.asarray(plan, dtype=np.float32)
            times = control.plan_times_s
            times = (np.arange(len(plan)) * 0.01 if times is None else np.asarray(times))
            self.plan_sample.append(k)
            self.plans.append(plan)
            self.plan_times.append(np.asarray(times, dtype=np.float32))
        if self._wheels:
            self.wheel_sample.append(k)
            self.wheel_rows.append(plant.wheel_data())

    def arrays(self) -> dict[str, np.ndarray]:
        """The states.npz entries (see the module docstring)."""
        out: dict[str, np.ndarray] = {"archive_every": np.array(self.every)}
        if self.plans:
            nodes = max(len(p) for p in self.plans)
            plan = np.full((len(self.plans), nodes, 5), np.nan, dtype=np.float32)
            times = np.full((len(self.plans), nodes), np.nan, dtype=np.float32)
            for i, (p, t) in enumerate(zip(self.plans, self.plan_times, strict=True)):
                plan[i, : len(p)] = p
                times[i, : len(t)] = t
            out.update(plan_sample=np.array(self.plan_sample), plan=plan, plan_times_s=times)
        if self.wheel_sample:
            out.update(wheel_sample=np.array(self.wheel_sample),
                       wheel_names=np.array(self.wheel_names),
                       wheel_axles=np.array(self.wheel_axles))
            for f in WHEEL_FIELDS:
                rows = np.array([np.asarray(getattr(w, f)) for w in self.wheel_rows])
                out[f"wheel_{f}"] = rows if f == "in_contact" else rows.astype(np.float32)
        return out
