"""Declarative scenarios: TOML files in scenarios/ (built-in) or anywhere on disk.

A scenario file has top-level keys `name`, `description`, `kind`
("convergence": NMPC always on from a set of initial states, paper Sec. IV-A;
"drift": scripted driver + supervisor, paper Sec. IV-B), `duration_s`, `seed`,
and sections [plant], [vehicle], [nmpc], [supervisor], [driver],
[convergence]. Unknown keys, wrong types and bad values are errors naming the
file and the field.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np

from controller.errors import ConfigError
from controller.nmpc import NmpcSettings
from controller.supervisor import SupervisorSettings
from controller.validation import check_fields, require
from controller.vehicle import VehicleParams
from drift_testbed import SCENARIOS_DIR
from drift_testbed.config import apply_overrides, build

KINDS = ("convergence", "drift")
PLANT_TYPES = ("single-track", "mujoco")


def _check_table(obj, time_field: str, value_field: str) -> None:
    t = getattr(obj, time_field)
    v = getattr(obj, value_field)
    require(len(t) >= 1, obj, time_field, "needs at least one point")
    require(len(t) == len(v), obj, value_field,
            f"has {len(v)} values but {time_field} has {len(t)} times")
    require(all(b > a for a, b in zip(t, t[1:], strict=False)), obj, time_field,
            "times must be strictly increasing")
    require(t[0] >= 0, obj, time_field, "times must be >= 0")


@dataclasses.dataclass(frozen=True)
class DriverTable:
    """Scripted driver: piecewise-linear time tables, held constant past the ends.

    | field | unit | meaning |
    | --- | --- | --- |
    | steer_time_s / steer_wheel_rad | s / rad | steering-wheel angle delta_d (left positive) |
    | throttle_time_s / throttle_pct | s / % | pedal tau_d in [0, 100] |
    """

    steer_time_s: tuple[float, ...] = (0.0,)
    steer_wheel_rad: tuple[float, ...] = (0.0,)
    throttle_time_s: tuple[float, ...] = (0.0,)
    throttle_pct: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        _check_table(self, "steer_time_s", "steer_wheel_rad")
        _check_table(self, "throttle_time_s", "throttle_pct")
        require(all(0.0 <= p <= 100.0 for p in self.throttle_pct), self, "throttle_pct",
                "pedal values must be in [0, 100] %")

    def steer(self, t: float) -> float:
        return float(np.interp(t, self.steer_time_s, self.steer_wheel_rad))

    def throttle(self, t: float) -> float:
        return float(np.interp(t, self.throttle_time_s, self.throttle_pct))


@dataclasses.dataclass(frozen=True)
class ConvergenceSettings:
    """Paper Sec. IV-A: fixed references, several initial states [V, beta, r, delta_c, tau_c].

    | field | unit | meaning |
    | --- | --- | --- |
    | speed_ref_mps / sideslip_ref_rad | m/s / rad | references V_ref, beta_ref |
    | initial_states | [m/s, rad, rad/s, rad, %] | one velocity-form state per run |
    | initial_state_names | - | a label per run |
    | speed_tol_mps, sideslip_tol_rad, yaw_rate_tol_radps | | band around the equilibrium |
    | target_time_s | s | converged before this time counts as success |
    """

    speed_ref_mps: float = 20.0
    sideslip_ref_rad: float = -0.43
    initial_states: tuple[tuple[float, ...], ...] = ()
    initial_state_names: tuple[str, ...] = ()
    speed_tol_mps: float = 0.2
    sideslip_tol_rad: float = 0.01
    yaw_rate_tol_radps: float = 0.01
    target_time_s: float = 10.0

    def __post_init__(self) -> None:
        check_fields(self)
        require(len(self.initial_states) >= 1, self, "initial_states", "needs at least one state")
        require(len(self.initial_state_names) == len(self.initial_states), self,
                "initial_state_names", "needs one name per initial state")
        for i, x in enumerate(self.initial_states):
            require(len(x) == 5, self, f"initial_states[{i}]",
                    "must be [V, beta, r, delta_c, tau_c]")
            require(x[0] > 1.0, self, f"initial_states[{i}]", "speed must be > 1 m/s")
        for name in ("speed_tol_mps", "sideslip_tol_rad", "yaw_rate_tol_radps", "target_time_s"):
            require(getattr(self, name) > 0, self, name, "must be > 0")
        require(self.speed_ref_mps > 1.0, self, "speed_ref_mps", "must be > 1 m/s")
        require(abs(self.sideslip_ref_rad) < math.pi / 2, self, "sideslip_ref_rad",
                "must be within (-pi/2, pi/2)")


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    kind: str
    duration_s: float
    seed: int
    plant_type: str
    plant_model: str
    plant: object  # the plant's own params dataclass
    vehicle: VehicleParams
    nmpc: NmpcSettings
    supervisor: SupervisorSettings
    driver: DriverTable
    initial_speed_mps: float
    convergence: ConvergenceSettings | None
    source: str

    @property
    def controller_rate_hz(self) -> float:
        return 1.0 / self.nmpc.sample_time_s


def plant_params_class(plant_type: str):
    if plant_type == "single-track":
        from drift_testbed.single_track_plant import SingleTrackPlantParams

        return SingleTrackPlantParams
    from drift_testbed.mujoco_params import MujocoPlantParams

    return MujocoPlantParams


_TOP_KEYS = {"name", "description", "kind", "duration_s", "seed", "initial_speed_mps", "plant",
             "vehicle", "nmpc", "supervisor", "driver", "convergence"}


def scenario_from_dict(data: dict, source: str) -> Scenario:
    where = source
    unknown = set(data) - _TOP_KEYS
    if unknown:
        key = sorted(unknown)[0]
        raise ConfigError(f"{where}: {key}: unknown key (known: {', '.join(sorted(_TOP_KEYS))})")

    def get(key, kind, default=None):
        if key not in data:
            if default is None:
                raise ConfigError(f"{where}: {key}: missing")
            return default
        value = data[key]
        ok = isinstance(value, kind) and not (kind in (int, float) and isinstance(value, bool))
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            ok, value = True, float(value)
        if not ok:
            raise ConfigError(f"{where}: {key}: expected {kind.__name__}, got {value!r}")
        return value

    name = get("name", str)
    kind = get("kind", str)
    if kind not in KINDS:
        raise ConfigError(f"{where}: kind: must be one of {KINDS}, got {kind!r}")
    duration = get("duration_s", float)
    if not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"{where}: duration_s: must be > 0, got {duration}")
    seed = get("seed", int, 0)
    if seed < 0:
        raise ConfigError(f"{where}: seed: must be >= 0, got {seed}")

    plant_data = dict(data.get("plant", {}))
    plant_type = plant_data.pop("type", "mujoco")
    if plant_type not in PLANT_TYPES:
        raise ConfigError(f"{where}: plant.type: must be one of {PLANT_TYPES}, got {plant_type!r}")
    plant_model = plant_data.pop("model", "rwd_car")
    if not isinstance(plant_model, str):
        raise ConfigError(f"{where}: plant.model: expected a string, got {plant_model!r}")
    if plant_type == "single-track" and plant_model != "rwd_car":
        raise ConfigError(f"{where}: plant.model: only for type = 'mujoco'")
    initial_speed = get("initial_speed_mps", float, 18.0)
    if not (math.isfinite(initial_speed) and initial_speed > 1.0):
        raise ConfigError(f"{where}: initial_speed_mps: must be > 1 m/s, got {initial_speed}")
    plant = build(plant_params_class(plant_type), plant_data, f"{where}: plant")
    vehicle = build(VehicleParams, data.get("vehicle", {}), f"{where}: vehicle")
    nmpc = build(NmpcSettings, data.get("nmpc", {}), f"{where}: nmpc")
    supervisor = build(SupervisorSettings, data.get("supervisor", {}), f"{where}: supervisor")
    driver = build(DriverTable, data.get("driver", {}), f"{where}: driver")
    convergence = None
    if kind == "convergence":
        if "convergence" not in data:
            raise ConfigError(f"{where}: convergence: section required for kind = 'convergence'")
        convergence = build(ConvergenceSettings, data["convergence"], f"{where}: convergence")
    elif "convergence" in data:
        raise ConfigError(f"{where}: convergence: only allowed for kind = 'convergence'")
    return Scenario(name=name, description=get("description", str, ""), kind=kind,
                    duration_s=duration, seed=seed, plant_type=plant_type,
                    plant_model=plant_model, plant=plant, vehicle=vehicle, nmpc=nmpc,
                    supervisor=supervisor, driver=driver, initial_speed_mps=initial_speed,
                    convergence=convergence, source=source)


def builtin_scenarios() -> dict[str, Path]:
    return {p.stem: p for p in sorted(SCENARIOS_DIR.glob("*.toml"))}


def resolve(name_or_path: str) -> Path:
    builtins = builtin_scenarios()
    if name_or_path in builtins:
        return builtins[name_or_path]
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ConfigError(f"{name_or_path}: scenario file not found")
        return path
    raise ConfigError(
        f"{name_or_path}: unknown scenario (built-in: {', '.join(builtins) or 'none'})"
    )


def load(name_or_path: str, overrides: list[str] | None = None) -> Scenario:
    path = resolve(name_or_path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    data = apply_overrides(data, overrides or [])
    return scenario_from_dict(data, str(path))
