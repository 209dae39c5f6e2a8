"""MuJoCo-only measurements of a car: whole-vehicle numbers of the compiled, settled model
(`drift-testbed model-info`). The open-loop manoeuvres and tyre curves every plant
shares are in drift_testbed.characterise (`drift-testbed plant-check`).
"""

from __future__ import annotations

import numpy as np

from controller.vehicle import VehicleParams
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.mujoco.lazy import mujoco
from drift_testbed.plants.mujoco.plant import MujocoPlant
from drift_testbed.plants.mujoco.variants import CORNERS, FRONT, mass_properties


# --- static / geometric ----------------------------------------------------------
def model_info(plant: MujocoPlant, vehicle: VehicleParams | None = None) -> dict:
    """Whole-vehicle numbers measured on the compiled, settled model."""
    vehicle = VehicleParams() if vehicle is None else vehicle
    m, d = plant.model, plant.data
    plant.reset(PlanarState(speed_mps=0.0))
    mujoco.mj_step(m, d, nstep=500)  # rest: reset already starts from the settled pose
    mujoco.mj_forward(m, d)
    props = mass_properties(m, d)
    wheels = {c: np.array(d.xpos[m.body(f"{c}_wheel").id]) for c in CORNERS}
    front_x = np.mean([wheels[c][0] for c in FRONT])
    rear_x = np.mean([wheels[c][0] for c in ("rl", "rr")])
    loads = plant.tyre_forces_body()[:, 2]
    return {
        "model": plant.model_name,
        "mass_kg": props.mass_kg,
        "yaw_inertia_kgm2": props.yaw_inertia_kgm2,
        "cog_to_front_axle_m": float(front_x - props.cog_world_m[0]),
        "cog_to_rear_axle_m": float(props.cog_world_m[0] - rear_x),
        "static_front_axle_load_n": float(loads[0] + loads[1]),
        "static_rear_axle_load_n": float(loads[2] + loads[3]),
        "wheel_radius_m": plant.wheel_radius_m,
        "rolling_radius_m": float(np.mean(plant.rolling_radius_m)),
        "track_width_m": float(wheels["fl"][1] - wheels["fr"][1]),
        "cog_height_m": float(props.cog_world_m[2]),
        "steering_ratio": vehicle.steering_ratio,
        "timestep_s": plant.timestep_s,
        "mujoco_version": mujoco.__version__,
    }
