"""How fast a plant runs alone: the one scripted input every plant's benchmark uses."""

from __future__ import annotations

import math
import time

from controller.errors import ConfigError
from drift_testbed.plants.api import PlanarState, Plant
from drift_testbed.plants.registry import make_plant

STEPS_PER_SAMPLE = 10  # inputs change at 100 Hz on a 1 kHz plant, as the controller's do
# a plant step of 0.1 us at 100 Hz; the plants step at 1 kHz (10 per sample)
MAX_PLANT_STEPS_PER_SAMPLE = 1e5


def plant_steps_per_sample(sample_time_s: float, plant_timestep_s: float,
                           where: str = "") -> int:
    """The whole number (>= 1) of plant steps in a controller sample, or a ConfigError
    (naming `where`): rounding would let the plant clock drift from the controller's, and
    a sample shorter than a plant step would freeze the plant. The scenario checks it on
    loading, the closed loop when it starts."""
    at = f"{where}: " if where else ""
    ratio = sample_time_s / plant_timestep_s
    if not ratio <= MAX_PLANT_STEPS_PER_SAMPLE:  # a tiny plant step: inf or a run of days
        raise ConfigError(f"{at}plant.timestep_s: {plant_timestep_s:g} s is more than "
                          f"{MAX_PLANT_STEPS_PER_SAMPLE:g} plant steps per controller sample "
                          f"({sample_time_s:g} s): the run would not end")
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ConfigError(f"{at}nmpc.sample_time_s: {sample_time_s:g} s is not a whole "
                          f"multiple (>= 1) of the plant step {plant_timestep_s:g} s, or the "
                          "plant clock drifts from the controller's")
    return n


def plant_real_time_factor(plant_name: str, duration_s: float = 10.0, params=None) -> float:
    """Simulated / wall time of the registered plant `plant_name` alone at its own step
    (params None: its defaults), with the scripted input below (the same for every plant)."""
    return scripted_real_time_factor(make_plant(plant_name, params), duration_s)


def scripted_real_time_factor(plant: Plant, duration_s: float) -> float:
    """Simulated / wall time of `plant` driven for duration_s from 15 m/s by a 0.5 Hz
    steering sine of +/- 0.05 rad (road wheel) at 30 % throttle, changed every 10 steps:
    a gentle manoeuvre, so that the number is the integrator's cost, not a spin's."""
    if not duration_s > 0:
        raise ConfigError(f"plant_real_time_factor: duration_s must be > 0, got {duration_s}")
    plant.reset(PlanarState(speed_mps=15.0))
    chunks = max(1, int(round(duration_s / (STEPS_PER_SAMPLE * plant.timestep_s))))
    start = time.perf_counter()
    for k in range(chunks):
        t = k * STEPS_PER_SAMPLE * plant.timestep_s
        plant.apply(0.05 * math.sin(2 * math.pi * 0.5 * t), 30.0)
        plant.step(STEPS_PER_SAMPLE)
    wall = time.perf_counter() - start
    return plant.time_s / wall
