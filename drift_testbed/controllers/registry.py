"""Controller registry: entry points of the group `drift_testbed.controllers`, each a
ControllerSpec whose build(scenario) returns a drift_testbed.controllers.Controller.

A scenario picks one with the top-level key `controller = "NAME"` (default
"assisted", the paper's supervisor + NMPC); `drift-testbed run --controller NAME`
overrides it.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping

from controller.errors import ConfigError
from controller.validation import short_repr
from drift_testbed.entry_points import load_group

ENTRY_POINT_GROUP = "drift_testbed.controllers"
DEFAULT_CONTROLLER = "assisted"


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """| field | meaning |
    | --- | --- |
    | name | the scenario's `controller` value that selects it |
    | build | build(scenario) -> Controller, from the scenario's [vehicle], [nmpc], [supervisor] |
    | description | one line for `drift-testbed list --controllers` |
    | settings_defaults | {section: {field: value}}: its defaults under the scenario's tables |
    | assists | whether it can take authority from the driver (False: the driver alone; the |
    |         | drift task then judges the car without activation and hand-back criteria) |
    """

    name: str
    build: Callable
    description: str = ""
    settings_defaults: Mapping[str, Mapping[str, object]] = dataclasses.field(
        default_factory=dict)
    assists: bool = True


@functools.cache
def _specs() -> dict[str, ControllerSpec]:
    return load_group(ENTRY_POINT_GROUP, ControllerSpec, "controller")


def controller_names() -> list[str]:
    return sorted(_specs())


def controller_specs() -> list[ControllerSpec]:
    return [_specs()[n] for n in controller_names()]


def get_controller_spec(name: str) -> ControllerSpec:
    specs = _specs()
    if not isinstance(name, str) or name not in specs:
        raise ConfigError(f"unknown controller {short_repr(name)} "
                          f"(registered: {', '.join(sorted(specs))})")
    return specs[name]


def build_controller(scenario):
    return get_controller_spec(scenario.controller).build(scenario)
