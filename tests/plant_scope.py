"""Which plants the project's tests run on, so that the suite's result does not depend on
what else is installed: the built-in plants (registered by drift-testbed itself) and the
repository's own example plant, tests/plugins/toy_plant (loaded from its folder, not
installed).

DRIFT_TESTBED_TEST_PLUGINS=1 adds every plant plug-in installed in the environment, so
that a plug-in author can run the whole suite on theirs (docs/plugins.md).
"""

from __future__ import annotations

import functools
import importlib.util
import os
import sys
from pathlib import Path

from drift_testbed.plants import builtin_plant_names, get_plant_spec, plant_names

PLUGINS_VARIABLE = "DRIFT_TESTBED_TEST_PLUGINS"
EXAMPLE_PLANT = Path(__file__).parent / "plugins" / "toy_plant" / "toy_plant" / "__init__.py"


def include_plugins() -> bool:
    return os.environ.get(PLUGINS_VARIABLE, "") == "1"


def registered_plant_names() -> list[str]:
    """The registered plants under test: the built-ins, and with the variable set every
    installed plug-in."""
    return plant_names() if include_plugins() else builtin_plant_names()


def registered_plant_specs() -> list:
    return [get_plant_spec(n) for n in registered_plant_names()]


@functools.cache
def example_plant_spec():
    """The SPEC of tests/plugins/toy_plant, imported from its folder (under its own
    module name, so that an installed copy does not clash)."""
    spec = importlib.util.spec_from_file_location("toy_plant_example", EXAMPLE_PLANT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module.SPEC


def plant_specs_under_test() -> list:
    """The registered plants under test and the repository's example plant (unless it
    is installed and already among them)."""
    specs = registered_plant_specs()
    example = example_plant_spec()
    if example.name not in {s.name for s in specs}:
        specs.append(example)
    return specs
