"""Controller registry: entry points of the group `drift_testbed.controllers`, each a
ControllerSpec whose build(scenario) returns a drift_testbed.controllers.Controller.

A scenario picks one with the top-level key `controller = "NAME"` (default
"assisted", the paper's supervisor + NMPC); `drift-testbed run --controller NAME`
overrides it. A plug-in that fails to load is left out with a warning; selecting it
is one clear error (drift_testbed.entry_points).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping

from drift_testbed.entry_points import Group, load_group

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
def controller_group() -> Group:
    """Every controller entry point, loaded once per process (Group.loaded, .broken)."""
    return load_group(ENTRY_POINT_GROUP, ControllerSpec, "controller")


def controller_names() -> list[str]:
    """The names of the controllers that loaded (a broken plug-in warns once)."""
    return controller_group().names()


def controller_specs() -> list[ControllerSpec]:
    return controller_group().objects()


def get_controller_spec(name: str) -> ControllerSpec:
    """The registered controller `name`; ConfigError (one line) if it is unknown, or is
    a plug-in that failed to load."""
    return controller_group().get(name)


def build_controller(scenario):
    return get_controller_spec(scenario.controller).build(scenario)
