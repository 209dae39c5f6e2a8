"""Build the plant a scenario asks for."""

from __future__ import annotations

from drift_testbed.plant_api import Plant


def make_plant(scenario, seed: int | None = None) -> Plant:
    seed = scenario.seed if seed is None else seed
    if scenario.plant_type == "single-track":
        from drift_testbed.single_track_plant import SingleTrackPlant

        return SingleTrackPlant(scenario.vehicle, scenario.plant)
    import dataclasses

    from drift_testbed.mujoco_plant import MujocoPlant

    # the plant keeps its own (nominal) motor and vehicle: the scenario's [vehicle]
    # section is the controller's model, and mismatch between the two is the point
    params = dataclasses.replace(scenario.plant, seed=seed)
    return MujocoPlant(model_name=scenario.plant_model, params=params)
