"""Calibration of the MuJoCo contact tyre: K per axle (car.xml <custom>) such that the
quasi-steady axle cornering stiffness is the controller's (Table I). A characterisation
of the MuJoCo plant, so it lives here: characterise imports plants, never the reverse.

    python -m drift_testbed.characterise.calibrate_mujoco [--speed 20] [--model rwd_car]

prints the numeric lines for car.xml and the static solreffriction for scene.xml.
Re-run it after any change to the tyre pairs, the impratio or the car's masses.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from controller.vehicle import VehicleParams
from drift_testbed.characterise.tyres import lateral_sweep
from drift_testbed.plants.mujoco.lazy import mujoco
from drift_testbed.plants.mujoco.params import MujocoPlantParams
from drift_testbed.plants.mujoco.plant import MujocoPlant
from drift_testbed.plants.mujoco.tyre import TyreConstants
from drift_testbed.plants.mujoco.variants import build_model


def calibrate(speed_mps: float = 20.0, iterations: int = 3, tolerance: float = 0.005,
              model: str = "rwd_car", progress=print) -> dict:
    """K per axle such that the quasi-steady axle cornering stiffness equals the
    VehicleParams (Table I) values at speed_mps.

    C is proportional to K (measured: C/K constant within 0.5 % for K 134-436 m/s^2),
    so each iteration rescales K by C_target / C_measured. Starts from the model's K.
    """
    vp = VehicleParams()
    target = np.array([vp.front_cornering_stiffness_npr, vp.rear_cornering_stiffness_npr])
    plant = MujocoPlant(MujocoPlantParams(model=model))
    k = np.array([plant.tyre.constants.k_front, plant.tyre.constants.k_rear])
    history = []
    for i in range(iterations):
        plant.tyre.k[:] = np.repeat(k, 2)
        sweep = lateral_sweep(plant, speed_mps, to_half_peak=True)
        measured = np.array([sweep.front.cornering_stiffness_npr,
                             sweep.rear.cornering_stiffness_npr])
        history.append({"k": k.tolist(), "cornering_stiffness_npr": measured.tolist()})
        progress(f"iteration {i}: K = {k.round(1).tolist()} m/s^2 -> C = "
                 f"{(measured / 1e3).round(1).tolist()} kN/rad (target "
                 f"{(target / 1e3).round(1).tolist()})")
        if np.all(np.abs(measured / target - 1.0) < tolerance):
            break
        k = k * target / measured
    return {"speed_mps": speed_mps, "k_front": float(k[0]), "k_rear": float(k[1]),
            "target_npr": target.tolist(), "iterations": history}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m drift_testbed.characterise.calibrate_mujoco",
                                     description="fit the tyre K per axle to the Table I "
                                     "cornering stiffness; prints the MJCF lines")
    parser.add_argument("--speed", type=float, default=20.0)
    parser.add_argument("--model", default="rwd_car")
    args = parser.parse_args(argv)
    res = calibrate(args.speed, model=args.model,
                    progress=lambda s: print(s, file=sys.stderr, flush=True))
    min_speed = TyreConstants.from_model(_compiled(args.model)).min_speed_mps
    print(f'<numeric name="tyre_k_front" data="{res["k_front"]:.1f}"/>')
    print(f'<numeric name="tyre_k_rear" data="{res["k_rear"]:.1f}"/>')
    print(f"scene.xml solreffriction: front \"-0 -{res['k_front'] / min_speed:.0f}\", rear "
          f"\"-0 -{res['k_rear'] / min_speed:.0f}\" (the schedule at {min_speed:g} m/s)")
    return 0


def _compiled(model_name: str) -> mujoco.MjModel:
    return build_model(model_name)


if __name__ == "__main__":
    sys.exit(main())
