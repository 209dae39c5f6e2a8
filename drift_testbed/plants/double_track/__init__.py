"""The double-track plant: a planar four-wheel car written from textbook vehicle dynamics.

Magic Formula tyres (Table I cornering stiffness, combined slip by the similarity
method), tyre relaxation, wheel spin with the motor through an open differential,
quasi-static load transfer, aero drag, and the MuJoCo car's steer-by-wire. An
independent plant the controller was not tuned on (docs/plants/double-track.md).

- params.py: DoubleTrackPlantParams, the `[plant]` fields of `type = "double-track"`;
- model.py: the equations as CasADi SX (tyres, loads, one integration step);
- plant.py: DoubleTrackPlant (buffers, steering delay, sensors, checks);
- its open-loop measurements: drift_testbed/characterise/double_track.py.
"""

from drift_testbed.plants.double_track.params import DoubleTrackPlantParams
from drift_testbed.plants.double_track.plant import DoubleTrackPlant
from drift_testbed.plants.perturbations import COMMON
from drift_testbed.plants.registry import PlantSpec

SPEC = PlantSpec(
    name="double-track",
    plant_class=DoubleTrackPlant,
    params_class=DoubleTrackPlantParams,
    perturbations=COMMON + ("cog_height_m", "steering_bandwidth_hz", "steering_delay_s"),
    description="planar four-wheel car: Magic Formula tyres, relaxation, wheel spin through "
                "an open differential, load transfer, steer-by-wire (1 kHz)",
)

__all__ = ["SPEC", "DoubleTrackPlant", "DoubleTrackPlantParams"]
