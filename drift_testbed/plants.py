"""Build the plant a scenario asks for."""

from __future__ import annotations

from drift_testbed.plant_api import Plant


def make_plant(scenario, seed: int | None = None) -> Plant:
    seed = scenario.seed if seed is None else seed
    if scenario.plant_type == "single-track":
        from drift_testbed.single_track_plant import SingleTrackPlant

        return SingleTrackPlant(scenario.vehicle, scenario.plant)
    from drift_testbed.mujoco_plant import MujocoPlant

    return MujocoPlant(params=scenario.plant, seed=seed)
