"""What the closed loop needs from a plant, and what a plant may offer beyond that.

A plant is a vehicle simulation stepped at a fixed rate. It holds its last
command (road-wheel angle, throttle) between calls of step(): the controller
runs at 100 Hz, plants step at 1 kHz (zero-order hold).

Every plant has the same constructor signature, so the registry
(drift_testbed.plants.registry) can build any of them from a scenario:

    PlantClass(params, *, vehicle, seed)

- params: the plant's own settings dataclass (the scenario's [plant] section);
- vehicle: the nominal car (the controller's model, the scenario's [vehicle]); a
  plant may take its dimensions or motor map from it, or ignore it;
- seed: the run's seed (noise and any other randomness come from it only).

Optional abilities are declared, not probed: `capabilities` says which of the
optional methods below a plant implements, and whether it applies the shared friction
step. Together with its PlantSpec's perturbations this is the one declaration of what
the plant models: the [plant] fields it accepts are derived from it
(drift_testbed.plants.registry.PlantSpec.modelled_fields).
"""

from __future__ import annotations

import abc
import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class PlanarState:
    """Initial planar state of a plant.

    | field | unit | meaning |
    | --- | --- | --- |
    | speed_mps | m/s | CoG speed V |
    | sideslip_rad | rad | beta = atan2(v_y, v_x) in the body frame |
    | yaw_rate_radps | rad/s | r |
    | x_m, y_m | m | CoG position in the world |
    | heading_rad | rad | yaw of the body x axis |
    | road_wheel_angle_rad | rad | front road-wheel angle delta |
    """

    speed_mps: float
    sideslip_rad: float = 0.0
    yaw_rate_radps: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0
    heading_rad: float = 0.0
    road_wheel_angle_rad: float = 0.0


@dataclasses.dataclass(frozen=True)
class WheelData:
    """Per-wheel tyre state, every array in the order of `names`.

    | field | unit | meaning |
    | --- | --- | --- |
    | names | - | wheel names, e.g. ("fl", "fr", "rl", "rr") or ("front", "rear") |
    | axles | - | "front" or "rear" for each wheel |
    | slip_ratio | - | (omega r_e - v_x) / max(abs(v_x), 0.5 m/s), wheel frame |
    | slip_angle_rad | rad | -atan2(v_y, abs(v_x)) at the hub, wheel frame (> 0 pushes left) |
    | normal_load_n | N | tyre normal load (0 when airborne) |
    | longitudinal_force_n | N | road force on the tyre along the wheel's x axis |
    | lateral_force_n | N | road force on the tyre along the wheel's y axis (left +) |
    | in_contact | - | whether the tyre touches the road |
    """

    names: tuple[str, ...]
    axles: tuple[str, ...]
    slip_ratio: np.ndarray
    slip_angle_rad: np.ndarray
    normal_load_n: np.ndarray
    longitudinal_force_n: np.ndarray
    lateral_force_n: np.ndarray
    in_contact: np.ndarray

    def axle_sum(self, field: str, axle: str) -> float:
        """Sum of one per-wheel field over the wheels of an axle ("front"/"rear")."""
        values = getattr(self, field)
        return float(sum(v for v, a in zip(values, self.axles, strict=True) if a == axle))

    def axle_mean(self, field: str, axle: str) -> float:
        values = [v for v, a in zip(getattr(self, field), self.axles, strict=True) if a == axle]
        return float(np.mean(values))


@dataclasses.dataclass(frozen=True)
class PlantCapabilities:
    """Optional abilities of a plant class (the methods it implements beyond `Plant`,
    and the road change it models).

    | field | meaning |
    | --- | --- |
    | mjcf_geometry | `mj_model` (a compiled MjModel) and `qpos()`: the car is drawn in 3D |
    | wheel_data | `wheel_data()` -> WheelData: per-wheel slips, loads and forces |
    | contact_coverage | `contact_coverage()` -> {wheel: share of plant steps in road contact} |
    | friction_step | it applies CommonPlantParams' friction step (friction_step_time_s, _scale) |
    | car_from_vehicle | its car is the scenario's [vehicle] (the controller's model) with |
    |                  | the [plant] perturbations applied, so telling the model a parameter |
    |                  | (sweep --oracle) must also take that perturbation off the plant |

    The friction step is a road whose mu changes during the run
    (drift_testbed.plants.FrictionStep); a plant without it refuses those two fields.
    """

    mjcf_geometry: bool = False
    wheel_data: bool = False
    contact_coverage: bool = False
    friction_step: bool = False
    car_from_vehicle: bool = False

    def names(self) -> list[str]:
        return [f.name for f in dataclasses.fields(self) if getattr(self, f.name)]


# what Plant.logged_truth reads (a subclass that redefines one of them gets the default)
_LOGGED_ACCESSORS = ("position_m", "heading_rad", "road_wheel_angle_rad", "speed_mps",
                     "sideslip_rad")


class Plant(abc.ABC):
    """A vehicle simulation stepped at a fixed rate with held commands."""

    #: what this plant is, as written into run outputs (e.g. "mujoco:rwd_car")
    label: str
    timestep_s: float
    capabilities: PlantCapabilities = PlantCapabilities()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        # a subclass of a plant with a fused logged_truth that redefines an accessor (a
        # plug-in built on MujocoPlant) gets the default, which asks the accessors: the
        # loop logs what they say, as before logged_truth existed
        if "logged_truth" not in cls.__dict__ and any(
                name in cls.__dict__ for name in _LOGGED_ACCESSORS):
            cls.logged_truth = Plant.logged_truth

    @abc.abstractmethod
    def reset(self, state: PlanarState) -> None: ...

    @abc.abstractmethod
    def apply(self, road_wheel_angle_rad: float, throttle_pct: float) -> None:
        """Set the commands held for the following steps."""

    @abc.abstractmethod
    def step(self, n: int = 1) -> None:
        """Advance n plant steps; raises controller.errors.StateError if the simulation
        cannot go on (non-finite state, a state outside the plant's validity)."""

    @property
    @abc.abstractmethod
    def time_s(self) -> float: ...

    @abc.abstractmethod
    def speed_mps(self) -> float: ...

    @abc.abstractmethod
    def sideslip_rad(self) -> float: ...

    @abc.abstractmethod
    def yaw_rate_radps(self) -> float: ...

    @abc.abstractmethod
    def position_m(self) -> np.ndarray:
        """CoG (x, y) in the world frame."""

    @abc.abstractmethod
    def heading_rad(self) -> float: ...

    @abc.abstractmethod
    def road_wheel_angle_rad(self) -> float:
        """The front road-wheel angle actually reached (actuator output)."""

    def measure(self) -> np.ndarray:
        """[V, beta, r] as a controller sees them (plants add latency and noise here)."""
        return np.array([self.speed_mps(), self.sideslip_rad(), self.yaw_rate_radps()])

    def logged_truth(self) -> tuple[float, float, float, float, float, float]:
        """(x_m, y_m, heading_rad, road_wheel_angle_rad, speed_mps, sideslip_rad): the true
        state the closed loop logs every sample, in one call. This default asks the
        accessors above; a plant whose accessors share work (MuJoCo's kinematics) gives
        the same numbers in one pass."""
        xy = self.position_m()
        return (xy[0], xy[1], self.heading_rad(), self.road_wheel_angle_rad(),
                self.speed_mps(), self.sideslip_rad())

    # --- optional, see `capabilities` -----------------------------------------------
    def wheel_data(self) -> WheelData:
        raise NotImplementedError(f"{type(self).__name__} has no wheel data")

    def contact_coverage(self) -> dict[str, float]:
        raise NotImplementedError(f"{type(self).__name__} does not track tyre contact")

    def qpos(self) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} has no MJCF geometry")
