"""Plant registry: every plant, built-in or not, is an entry point of the group
`drift_testbed.plants` whose object is a PlantSpec.

A package adds a plant without touching drift_testbed:

    # its pyproject.toml
    [project.entry-points."drift_testbed.plants"]
    my-car = "my_package.plant:SPEC"

    # my_package/plant.py
    SPEC = PlantSpec(name="my-car", plant_class=MyPlant, params_class=MyParams,
                     perturbations=("friction", "mass"), description="...")

Scenarios then say `[plant] type = "my-car"`, and `drift-testbed run SCENARIO
--plant my-car` runs any scenario on it. Worker processes of sweeps (local or
Dask) find the plant the same way, by its name, in their own environment.

What a plant models is declared once: `perturbations` here and the plant class's
`capabilities` (friction_step among them). The [plant] fields it accepts are derived
from that (PlantSpec.modelled_fields): its settings class's own fields, the field of
each declared perturbation, the friction step's fields if it has that capability. A
shared CommonPlantParams field it inherits but does not model is refused by the
scenario loader and by PlantSpec.build, so that no study silently varies a field the
plant ignores.

A plug-in that fails to load (an import error, a bad SPEC) is left out with a warning
(drift_testbed.entry_points); every other plant works.
"""

from __future__ import annotations

import dataclasses
import functools

from controller.errors import ConfigError
from controller.validation import short_repr
from controller.vehicle import VehicleParams
from drift_testbed.entry_points import Group, load_group
from drift_testbed.plants import perturbations
from drift_testbed.plants.api import Plant, PlantCapabilities
from drift_testbed.plants.common import FRICTION_STEP_FIELDS, CommonPlantParams, common_fields

ENTRY_POINT_GROUP = "drift_testbed.plants"
# The paper's plant rate (1 kHz), for plants whose settings have no `timestep_s` field.
DEFAULT_PLANT_TIMESTEP_S = 0.001


@dataclasses.dataclass(frozen=True)
class PlantSpec:
    """A registered plant.

    | field | meaning |
    | --- | --- |
    | name | the `[plant] type` that selects it |
    | plant_class | a Plant subclass, built as plant_class(params, vehicle=..., seed=...) |
    | params_class | frozen dataclass of its `[plant]` fields (validated, errors name the field) |
    | perturbations | the perturbations it models: catalogue names or Perturbation objects |
    | description | one line for `drift-testbed list --plants` |

    With the plant class's `capabilities` this is the declaration of what the plant
    models; modelled_fields() is derived from it.
    """

    name: str
    plant_class: type
    params_class: type
    perturbations: tuple = ()
    description: str = ""

    @property
    def capabilities(self) -> PlantCapabilities:
        return self.plant_class.capabilities

    def supported_perturbations(self) -> dict:
        """{name: Perturbation} of the declared perturbations."""
        return perturbations.resolve(self.perturbations)

    def modelled_fields(self) -> tuple[str, ...]:
        """The [plant] fields this plant models, in its settings class's order: the
        class's own fields (those not inherited from CommonPlantParams), the field of
        each declared perturbation and, with capabilities.friction_step, the friction
        step's two fields."""
        own = set(_field_names(self.params_class)) - set(_inherited_shared(self.params_class))
        own |= {p.key for p in self.supported_perturbations().values()}
        if self.capabilities.friction_step:
            own |= set(FRICTION_STEP_FIELDS)
        return tuple(f for f in _field_names(self.params_class) if f in own)

    def unmodelled_fields(self) -> tuple[str, ...]:
        """Fields its settings class has (inherited from CommonPlantParams) but the plant
        does not model: a scenario may not set them."""
        modelled = set(self.modelled_fields())
        return tuple(f for f in _field_names(self.params_class) if f not in modelled)

    def check_modelled(self, params) -> None:
        """ConfigError if params set a field the plant does not model to anything but
        its default (the plant would ignore it)."""
        defaults = {f.name: f.default for f in dataclasses.fields(self.params_class)}
        for name in self.unmodelled_fields():
            value = getattr(params, name)
            if value != defaults[name]:
                raise ConfigError(f"{name}: {short_repr(value)} given, but "
                                  f"{not_modelled(self, name)}")

    def plant_timestep_s(self, params) -> float:
        """The plant step the controller's sample time must be a multiple of: the params'
        `timestep_s` field if they have one, else 1 ms (the paper's 1 kHz)."""
        return float(getattr(params, "timestep_s", DEFAULT_PLANT_TIMESTEP_S))

    def build(self, params=None, *, vehicle: VehicleParams | None = None,
              seed: int = 0) -> Plant:
        params = self.params_class() if params is None else params
        if not isinstance(params, self.params_class):
            raise ConfigError(f"plant {self.name!r}: params must be {self.params_class.__name__},"
                              f" got {type(params).__name__}")
        self.check_modelled(params)
        return self.plant_class(params, vehicle=vehicle or VehicleParams(), seed=seed)


def not_modelled(spec: PlantSpec, field: str) -> str:
    """The sentence of a 'does not model' error (scenario loader, PlantSpec.build)."""
    return (f"plant {spec.name!r} does not model {field} (drift-testbed list --plants "
            "shows what each plant models)")


def _field_names(cls) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _inherited_shared(cls) -> list[str]:
    """The CommonPlantParams fields a settings class inherits (none if it does not
    subclass it: then every field is its own)."""
    return common_fields() if issubclass(cls, CommonPlantParams) else []


def check_spec(spec: PlantSpec) -> None:
    """ConfigError if a PlantSpec cannot work: its classes are not a Plant and a
    dataclass, a declared perturbation is unknown or has no field, the friction step
    is declared without its fields. The registry runs it on every entry point (a
    failing one is a broken plug-in)."""
    where = f"plant {spec.name!r}"
    if not (isinstance(spec.plant_class, type) and issubclass(spec.plant_class, Plant)):
        raise ConfigError(f"{where}: plant_class must subclass drift_testbed.plants.Plant")
    if not (isinstance(spec.params_class, type) and dataclasses.is_dataclass(spec.params_class)):
        raise ConfigError(f"{where}: params_class must be a dataclass")
    if not isinstance(spec.capabilities, PlantCapabilities):
        raise ConfigError(f"{where}: {spec.plant_class.__name__}.capabilities must be a "
                          "PlantCapabilities")
    fields = set(_field_names(spec.params_class))
    for p in spec.supported_perturbations().values():
        if p.key not in fields:
            raise ConfigError(f"{where}: perturbation {p.name!r} needs the field "
                              f"{p.key!r}, which {spec.params_class.__name__} lacks")
    missing = [f for f in FRICTION_STEP_FIELDS if f not in fields]
    if spec.capabilities.friction_step and missing:
        raise ConfigError(f"{where}: capability friction_step needs the fields "
                          f"{', '.join(missing)}, which {spec.params_class.__name__} lacks "
                          "(subclass CommonPlantParams)")


@functools.cache
def plant_group() -> Group:
    """Every plant entry point, loaded once per process: Group.loaded, .broken (the
    plug-ins that failed, with their errors), .built_in(name)."""
    return load_group(ENTRY_POINT_GROUP, PlantSpec, "plant", check=check_spec)


def plant_names() -> list[str]:
    """The names of the plants that loaded (a broken plug-in warns once, on stderr)."""
    return plant_group().names()


def builtin_plant_names() -> list[str]:
    """The plants drift-testbed registers itself (pyproject.toml), not plug-ins."""
    group = plant_group()
    return sorted(n for n in group.loaded if group.built_in(n))


def get_plant_spec(name: str) -> PlantSpec:
    """The registered plant `name`; ConfigError (one line) if it is unknown, or is a
    plug-in that failed to load."""
    return plant_group().get(name)


def plant_specs() -> list[PlantSpec]:
    return plant_group().objects()


def make_plant(name: str, params=None, *, vehicle: VehicleParams | None = None,
               seed: int = 0) -> Plant:
    """Build the registered plant `name` (params None: its defaults)."""
    return get_plant_spec(name).build(params, vehicle=vehicle, seed=seed)
