"""Real-time factor of the MuJoCo plant alone (1 kHz, scripted inputs at 100 Hz), for the
calibrated tyre (default) and the legacy one (no per-step tyre schedule).

    python benchmarks/bench_plant.py [duration_s]
"""

import sys

from drift_testbed.plants.mujoco.params import MujocoPlantParams
from drift_testbed.plants.timing import plant_real_time_factor

if __name__ == "__main__":
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 20.0
    plant_real_time_factor("mujoco", 1.0)  # warm-up: first steps pay for caches and allocation
    for tyre in ("calibrated", "legacy"):
        rtf = plant_real_time_factor("mujoco", duration, MujocoPlantParams(tyre=tyre))
        print(f"plant_real_time_factor tyre={tyre} {rtf:.1f} (goal >= 30)")
