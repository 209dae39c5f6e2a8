"""Declarative scenarios: TOML files in scenarios/ (built-in) or anywhere on disk.

A scenario file has top-level keys `name`, `description`, `kind`
("convergence": NMPC always on from a set of initial states, paper Sec. IV-A;
"drift": scripted driver + controller, paper Sec. IV-B), `duration_s`, `seed`,
`initial_speed_mps`, `controller` (a registered controller, default "assisted")
and sections [plant] (`type` = a registered plant, default "mujoco", and that
plant's own fields), [vehicle] (the controller's model), [nmpc], [supervisor],
[driver], [convergence] and [task] (`name` = a registered task, default by kind:
drift_testbed.tasks.registry.DEFAULT_TASKS, and that task's thresholds). Unknown keys,
wrong types and bad values are errors naming the file and the field.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np

from controller.errors import ConfigError
from controller.friction import FrictionEstimatorSettings
from controller.nmpc import NmpcSettings
from controller.supervisor import SupervisorSettings
from controller.validation import check_fields, require, require_range, short_repr
from controller.vehicle import VehicleParams
from drift_testbed.config import (
    apply_overrides,
    build,
    parse_toml,
    read_regular_file,
    read_text_file,
)
from drift_testbed.controllers.registry import DEFAULT_CONTROLLER, get_controller_spec
from drift_testbed.plants.registry import get_plant_spec, not_modelled
from drift_testbed.plants.timing import plant_steps_per_sample
from drift_testbed.resources import scenarios_dir
from drift_testbed.tasks.api import Task
from drift_testbed.tasks.registry import DEFAULT_TASKS, get_task_spec

KINDS = ("convergence", "drift")
DEFAULT_PLANT = "mujoco"
SECTIONS = ("plant", "vehicle", "nmpc", "estimator", "supervisor", "driver", "convergence",
            "task")
# One hour of simulated time: 360 000 controller samples, whose logs the recorder
# preallocates (about 100 MB); longer studies are several runs.
MAX_DURATION_S = 3600.0
MAX_SEED = 2**32 - 1  # numpy seeds; sweeps derive per-run seeds below it
# A scenario's name becomes the default run folder runs/<name>: a name, never a path.
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")
# The steering wheel's lock (paper Sec. IV: delta_c max = 3 pi rad).
STEER_WHEEL_LOCK_RAD = 3 * math.pi
MAX_TABLE_POINTS = 100_000  # a 1000 s drive recorded at 100 Hz
# "linear": the scripted tables of the paper's timeline; "hold": a recorded drive, whose
# samples must replay exactly (a live driver cannot look half a sample ahead)
INTERPOLATIONS = ("linear", "hold")
MAX_HOLD_WINDOWS = 1000  # far more than any timeline has drift requests
MAX_INITIAL_STATES = 50
MAX_SPEED_MPS = 100.0  # 360 km/h: beyond any car the plants model


def check_name(name: str, field: str = "name") -> None:
    if not NAME_PATTERN.match(name) or ".." in name:
        raise ConfigError(f"{field}: {short_repr(name)} is not a name: use ASCII letters, digits, "
                          "'.', '_' and '-' (at most 100, no '..'); it names the run folder")


def _check_table(obj, time_field: str, value_field: str) -> None:
    t = getattr(obj, time_field)
    v = getattr(obj, value_field)
    require(len(t) >= 1, obj, time_field, "needs at least one point")
    require(len(t) <= MAX_TABLE_POINTS, obj, time_field,
            f"has {len(t)} points, more than {MAX_TABLE_POINTS}")
    require(t[0] >= 0, obj, time_field, "times must be >= 0")
    require(t[-1] <= 10 * MAX_DURATION_S, obj, time_field,
            f"times must be <= {10 * MAX_DURATION_S:g} s")
    require(all(b > a for a, b in zip(t, t[1:], strict=False)), obj, time_field,
            "times must be strictly increasing")
    require(len(v) >= 1, obj, value_field, "needs at least one value")
    require(len(t) == len(v), obj, value_field,
            f"has {len(v)} values but {time_field} has {len(t)} times")


@dataclasses.dataclass(frozen=True)
class RunSettings:
    """The top-level keys of a scenario.

    | field | unit | meaning |
    | --- | --- | --- |
    | name | - | the scenario's name (default run folder runs/<name>) |
    | description | - | one line for `drift-testbed list` |
    | kind | - | "drift" (driver + controller, Sec. IV-B) or "convergence" (Sec. IV-A) |
    | duration_s | s | simulated time of a run |
    | seed | - | the run's seed (plant noise, anything random) |
    | initial_speed_mps | m/s | speed of the straight-line start of drift runs |
    | controller | - | a registered controller (`drift-testbed list --controllers`) |
    """

    name: str
    kind: str
    duration_s: float
    description: str = ""
    seed: int = 0
    initial_speed_mps: float = 18.0
    controller: str = DEFAULT_CONTROLLER

    def __post_init__(self) -> None:
        check_fields(self)
        try:
            check_name(self.name)
        except ConfigError as exc:
            raise ConfigError(f"RunSettings.{exc}") from None
        require(self.kind in KINDS, self, "kind",
                f"must be one of {KINDS}, got {short_repr(self.kind)}")
        require_range(self, "duration_s", 0.0, MAX_DURATION_S, low_open=True, unit="s",
                      why="runs are preallocated; split longer studies")
        require_range(self, "seed", 0, MAX_SEED)
        require_range(self, "initial_speed_mps", 1.0, MAX_SPEED_MPS, low_open=True,
                      unit="m/s", why="the single-track model is singular near standstill")
        require(len(self.description) <= 500, self, "description", "longer than 500 characters")
        try:
            get_controller_spec(self.controller)
        except ConfigError as exc:
            raise ConfigError(f"RunSettings.controller: {exc}") from None


@dataclasses.dataclass(frozen=True)
class DriverTable:
    """Scripted driver: time tables, held constant past the ends.

    | field | unit | meaning |
    | --- | --- | --- |
    | steer_time_s / steer_wheel_rad | s / rad | steering-wheel angle delta_d (left positive) |
    | throttle_time_s / throttle_pct | s / % | pedal tau_d in [0, 100] |
    | interpolation | - | "linear" (default) or "hold" (below) |
    | hold_windows_s | [s, s] | [start, end] pairs where the hold error is scored |

    "linear": piecewise linear; a sample holds the table half a sample ahead (what the
    actuators hold over the sample then matches the ramp on average). "hold": each
    point's value holds from its time until the next point's; a sample reads, and
    holds, the value at its own instant. Recorded drives use "hold" (docs/drive.md):
    a live driver cannot look ahead, and its recording must replay sample for sample.
    hold_windows_s unset (default): the stretches of constant, non-zero steering.
    """

    steer_time_s: tuple[float, ...] = (0.0,)
    steer_wheel_rad: tuple[float, ...] = (0.0,)
    throttle_time_s: tuple[float, ...] = (0.0,)
    throttle_pct: tuple[float, ...] = (0.0,)
    interpolation: str = "linear"
    hold_windows_s: tuple[tuple[float, ...], ...] | None = None

    def __post_init__(self) -> None:
        check_fields(self)
        _check_table(self, "steer_time_s", "steer_wheel_rad")
        _check_table(self, "throttle_time_s", "throttle_pct")
        require(self.interpolation in INTERPOLATIONS, self, "interpolation",
                f"must be one of {INTERPOLATIONS}, got {short_repr(self.interpolation)}")
        windows = self.hold_windows_s or ()
        require(len(windows) <= MAX_HOLD_WINDOWS, self, "hold_windows_s",
                f"has {len(windows)} windows, more than {MAX_HOLD_WINDOWS}")
        for i, w in enumerate(windows):
            require(len(w) == 2 and 0.0 <= w[0] < w[1] <= 10 * MAX_DURATION_S, self,
                    f"hold_windows_s[{i}]", "must be [start, end] with 0 <= start < end <= "
                    f"{10 * MAX_DURATION_S:g} s")
        require(all(0.0 <= p <= 100.0 for p in self.throttle_pct), self, "throttle_pct",
                "pedal values must be in [0, 100] %")
        require(all(abs(v) <= STEER_WHEEL_LOCK_RAD for v in self.steer_wheel_rad), self,
                "steer_wheel_rad", "steering-wheel angles must be within +/- 3 pi rad (the "
                "wheel's lock, paper Sec. IV)")

    def steer(self, t: float) -> float:
        return table_value(t, self.steer_time_s, self.steer_wheel_rad, self.interpolation)

    def throttle(self, t: float) -> float:
        return table_value(t, self.throttle_time_s, self.throttle_pct, self.interpolation)


# A "hold" point counts from its own time on; times written to 1 us (a recording's
# times are sample times, k * sample time, rounded) must not miss their sample by a
# rounding error, and no controller samples faster than 1 kHz.
HOLD_TIME_TOLERANCE_S = 1e-7


def table_value(t: float, times, values, interpolation: str) -> float:
    if interpolation == "hold":
        i = int(np.searchsorted(times, t + HOLD_TIME_TOLERANCE_S, side="right")) - 1
        return float(values[max(i, 0)])
    return float(np.interp(t, times, values))


@dataclasses.dataclass(frozen=True)
class ConvergenceSettings:
    """Paper Sec. IV-A: fixed references, several initial states [V, beta, r, delta_c, tau_c].

    | field | unit | meaning |
    | --- | --- | --- |
    | speed_ref_mps / sideslip_ref_rad | m/s / rad | references V_ref, beta_ref |
    | initial_states | [m/s, rad, rad/s, rad, %] | one velocity-form state per run |
    | initial_state_names | - | a label per run |

    When a run counts as converged is the convergence task's ([task] fields,
    drift_testbed.tasks.convergence.ConvergenceThresholds).
    """

    speed_ref_mps: float = 20.0
    sideslip_ref_rad: float = -0.43
    initial_states: tuple[tuple[float, ...], ...] = ()
    initial_state_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        check_fields(self)
        require(1 <= len(self.initial_states) <= MAX_INITIAL_STATES, self, "initial_states",
                f"needs 1 to {MAX_INITIAL_STATES} states, got {len(self.initial_states)}")
        for i, x in enumerate(self.initial_states):
            where = f"initial_states[{i}]"
            require(len(x) == 5, self, where, "must be [V, beta, r, delta_c, tau_c]")
            require(1.0 < x[0] <= MAX_SPEED_MPS, self, where,
                    f"speed must be in (1, {MAX_SPEED_MPS:g}] m/s")
            require(abs(x[1]) < math.pi / 2, self, where, "sideslip must be within (-pi/2, pi/2)")
            require(abs(x[2]) <= 10.0, self, where, "yaw rate must be within +/- 10 rad/s")
            require(abs(x[3]) <= STEER_WHEEL_LOCK_RAD, self, where,
                    "steering-wheel angle must be within +/- 3 pi rad")
            require(-100.0 <= x[4] <= 100.0, self, where, "throttle must be in [-100, 100] %")
        require(len(self.initial_state_names) == len(self.initial_states), self,
                "initial_state_names", "needs one name per initial state")
        require(all(0 < len(n) <= 100 for n in self.initial_state_names), self,
                "initial_state_names", "names must have 1 to 100 characters")
        require_range(self, "speed_ref_mps", 1.0, MAX_SPEED_MPS, low_open=True, unit="m/s")
        require_range(self, "sideslip_ref_rad", -math.pi / 2, math.pi / 2, low_open=True,
                      high_open=True, unit="rad")


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    kind: str
    duration_s: float
    seed: int
    plant_name: str  # registered plant (the [plant] type)
    plant: object  # the plant's own params dataclass
    controller: str  # registered controller
    vehicle: VehicleParams
    nmpc: NmpcSettings
    supervisor: SupervisorSettings
    estimator: FrictionEstimatorSettings
    driver: DriverTable
    initial_speed_mps: float
    convergence: ConvergenceSettings | None
    source: str
    task: Task  # what the run is for and when it succeeds (drift_testbed.tasks)

    @property
    def plant_spec(self):
        return get_plant_spec(self.plant_name)

    def build_plant(self, seed: int | None = None):
        """The scenario's plant, with the scenario's seed unless another is given."""
        return self.plant_spec.build(self.plant, vehicle=self.vehicle,
                                     seed=self.seed if seed is None else seed)


def _section(data: dict, name: str, where: str) -> dict:
    value = data.get(name, {})
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: {name}: expected a table, got {short_repr(value)}")
    return value


def scenario_from_dict(data: dict, source: str) -> Scenario:
    """A validated Scenario from a parsed scenario file (after --set overrides)."""
    where = source
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a table of settings")
    header = {k: v for k, v in data.items() if k not in SECTIONS}
    run_keys = ", ".join(f.name for f in dataclasses.fields(RunSettings))
    for key in header:
        if key not in {f.name for f in dataclasses.fields(RunSettings)}:
            raise ConfigError(f"{where}: {key}: unknown key (top-level keys: {run_keys}; "
                              f"sections: {', '.join(SECTIONS)})")
    run = build(RunSettings, header, f"{where}: ", sep="")
    sections = {name: _section(data, name, where) for name in SECTIONS}
    plant_data = dict(sections["plant"])
    plant_name = plant_data.pop("type", DEFAULT_PLANT)
    try:
        plant_spec = get_plant_spec(plant_name)
    except ConfigError as exc:
        raise ConfigError(f"{where}: plant.type: {exc}") from None
    check_plant_fields(plant_spec, plant_data, where)
    plant = build(plant_spec.params_class, plant_data, f"{where}: plant")
    # the controller's own defaults (e.g. "paper"), under what the scenario says
    defaults = get_controller_spec(run.controller).settings_defaults
    vehicle = build(VehicleParams, {**defaults.get("vehicle", {}), **sections["vehicle"]},
                    f"{where}: vehicle")
    nmpc = build(NmpcSettings, {**defaults.get("nmpc", {}), **sections["nmpc"]},
                 f"{where}: nmpc")
    supervisor = build(SupervisorSettings, {**defaults.get("supervisor", {}),
                                            **sections["supervisor"]}, f"{where}: supervisor")
    estimator = build(FrictionEstimatorSettings, {**defaults.get("estimator", {}),
                                                  **sections["estimator"]},
                      f"{where}: estimator")
    driver = build(DriverTable, sections["driver"], f"{where}: driver")
    plant_steps_per_sample(nmpc.sample_time_s, plant_spec.plant_timestep_s(plant), where)
    step_s = getattr(plant, "friction_step_time_s", None)
    if step_s is not None and step_s >= run.duration_s:
        raise ConfigError(f"{where}: plant.friction_step_time_s: {step_s:g} s is not before "
                          f"the end of the run (duration_s {run.duration_s:g} s): the step "
                          "would never happen")
    latency_s = getattr(plant, "latency_s", 0.0)
    if latency_s >= run.duration_s:
        raise ConfigError(f"{where}: plant.latency_s: {latency_s:g} s is not shorter than the "
                          f"run (duration_s {run.duration_s:g} s): the controller would only "
                          "ever see the initial state")
    if run.duration_s < nmpc.sample_time_s:
        raise ConfigError(f"{where}: duration_s: {run.duration_s:g} s is shorter than one "
                          f"controller sample (nmpc.sample_time_s {nmpc.sample_time_s:g} s): "
                          "the run would have nothing to simulate")
    convergence = None
    if run.kind == "convergence":
        if "convergence" not in data:
            raise ConfigError(f"{where}: convergence: section required for kind = 'convergence'")
        convergence = build(ConvergenceSettings, sections["convergence"],
                            f"{where}: convergence")
    elif "convergence" in data:
        raise ConfigError(f"{where}: convergence: only allowed for kind = 'convergence' "
                          f"(top-level keys: {run_keys}; sections: {', '.join(SECTIONS)})")
    return Scenario(name=run.name, description=run.description, kind=run.kind,
                    duration_s=run.duration_s, seed=run.seed, plant_name=plant_name,
                    plant=plant, controller=run.controller, vehicle=vehicle, nmpc=nmpc,
                    supervisor=supervisor, estimator=estimator, driver=driver,
                    initial_speed_mps=run.initial_speed_mps, convergence=convergence,
                    source=source, task=_task(sections["task"], run.kind, where))


def _task(data: dict, kind: str, where: str) -> Task:
    """The scenario's task: [task] name (default: the kind's) with its thresholds."""
    data = dict(data)
    name = data.pop("name", DEFAULT_TASKS[kind])
    try:
        spec = get_task_spec(name)
    except ConfigError as exc:
        raise ConfigError(f"{where}: task.name: {exc}") from None
    if kind not in spec.kinds:
        raise ConfigError(f"{where}: task.name: task {name!r} judges kind "
                          f"{' or '.join(map(repr, spec.kinds))} runs, not kind {kind!r}")
    return spec.build(build(spec.thresholds_class, data, f"{where}: task"))


def check_plant_fields(spec, plant_data: dict, where: str) -> None:
    """A [plant] field the plant does not model (a shared CommonPlantParams field it
    inherits but ignores, PlantSpec.unmodelled_fields) is refused: a study must not
    vary what the plant ignores. Fields it has not at all are refused by build()."""
    unmodelled = spec.unmodelled_fields()
    for key in plant_data:
        if key in unmodelled:
            raise ConfigError(f"{where}: plant.{key}: {not_modelled(spec, key)}")


def builtin_scenarios() -> dict[str, Path]:
    return {p.stem: p for p in sorted(scenarios_dir().glob("*.toml"))}


def resolve(name_or_path: str) -> Path:
    builtins = builtin_scenarios()
    if name_or_path in builtins:
        return builtins[name_or_path]
    if not name_or_path:
        raise ConfigError("SCENARIO: empty (give a built-in name or a .toml path)")
    path = Path(name_or_path)
    if path.is_dir():
        raise ConfigError(f"{name_or_path}: is a folder, not a scenario file")
    if path.suffix == ".toml" or path.exists():
        if path.exists() and not path.is_file():  # a FIFO or a device: never read
            read_regular_file(path, "scenario file")
        if not path.is_file():
            raise ConfigError(f"{name_or_path}: scenario file not found")
        return path
    raise ConfigError(
        f"{name_or_path}: unknown scenario (built-in: {', '.join(builtins) or 'none'})"
    )


def switch_plant(data: dict, plant_name: str) -> tuple[dict, list[str]]:
    """The scenario dict on another registered plant: [plant] fields that plant models
    are kept, the others dropped (returned, so the caller can say so: switch_note)."""
    spec = get_plant_spec(plant_name)
    known = set(spec.modelled_fields())
    old = data.get("plant", {})
    if not isinstance(old, dict):
        raise ConfigError(f"plant: expected a table, got {short_repr(old)}")
    kept = {k: v for k, v in old.items() if k in known}
    dropped = sorted(k for k in old if k not in known and k != "type")
    return {**data, "plant": {"type": plant_name, **kept}}, dropped


def switch_note(plant_name: str, dropped: list[str]) -> str:
    """What `--plant NAME` tells the user about the fields switch_plant dropped."""
    return (f"--plant {plant_name}: dropped [plant] fields it does not model: "
            f"{', '.join(dropped)}")


def read_scenario_file(path: Path) -> dict:
    return parse_toml(read_text_file(path, "scenario file"), str(path))


def load(name_or_path: str, overrides: list[str] | None = None, *, plant: str | None = None,
         controller: str | None = None, notes: list[str] | None = None) -> Scenario:
    """A scenario by built-in name or path, with --set overrides; `plant` / `controller`
    run it on another registered plant / controller (applied before the overrides).
    `notes` collects what the plant switch dropped."""
    path = resolve(name_or_path)
    data = read_scenario_file(path)
    if plant is not None:
        try:
            data, dropped = switch_plant(data, plant)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
        if dropped and notes is not None:
            notes.append(switch_note(plant, dropped))
    if controller is not None:
        data = {**data, "controller": controller}
    data = apply_overrides(data, overrides or [])
    return scenario_from_dict(data, str(path))
