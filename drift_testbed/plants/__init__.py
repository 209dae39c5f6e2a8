"""Vehicle plants: the interface (api), the registry, the helpers a plant is written
with, and the built-in plants.

Everything a plant plug-in needs is importable from here (docs/plugins.md):
- the interface: `Plant`, `PlanarState`, `WheelData`, `PlantCapabilities`;
- registration: `PlantSpec` (under the entry-point group `drift_testbed.plants`);
- settings: `CommonPlantParams` (the shared perturbation fields) and the validation
  helpers a settings dataclass calls in `__post_init__` (`check_fields`, `require`,
  `require_range`, `short_repr`, raising `ConfigError`);
- implementing the shared fields: `DelayedNoisySensor` (latency and noise of
  measure()), `FrictionStep` and `after_friction_step` (the friction step),
  `finite_command` (apply() refuses NaN / inf with `StateError`);
- checking it: `drift_testbed.plants.contract` (`check_plant(name)`).

Where to change things:
- a new plant: subclass `Plant` (api.py), give it a settings dataclass (subclass
  `CommonPlantParams` to get the shared perturbations) and register a `PlantSpec`
  under the entry-point group `drift_testbed.plants` (registry.py);
- the nominal single-track plant: single_track.py;
- the MuJoCo car: mujoco/ (plant wrapper, settings, MjSpec variants) and the
  MJCF itself in models/mjcf/<name>/.
"""

from controller.errors import ConfigError, StateError
from controller.validation import check_fields, require, require_range, short_repr
from drift_testbed.plants.api import PlanarState, Plant, PlantCapabilities, WheelData
from drift_testbed.plants.common import (
    CommonPlantParams,
    FrictionStep,
    SteerByWireParams,
    after_friction_step,
    finite_command,
)
from drift_testbed.plants.registry import (
    PlantSpec,
    builtin_plant_names,
    get_plant_spec,
    make_plant,
    plant_names,
    plant_specs,
)
from drift_testbed.plants.sensors import DelayedNoisySensor

__all__ = [
    "CommonPlantParams",
    "ConfigError",
    "DelayedNoisySensor",
    "FrictionStep",
    "Plant",
    "PlanarState",
    "PlantCapabilities",
    "PlantSpec",
    "StateError",
    "SteerByWireParams",
    "WheelData",
    "after_friction_step",
    "builtin_plant_names",
    "check_fields",
    "finite_command",
    "get_plant_spec",
    "make_plant",
    "plant_names",
    "plant_specs",
    "require",
    "require_range",
    "short_repr",
]
