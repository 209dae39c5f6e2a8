"""Task registry: entry points of the group `drift_testbed.tasks`, each a TaskSpec.

A scenario picks one with `[task] name = "NAME"` (default: its kind's, DEFAULT_TASKS)
and may set that task's thresholds in the same table; `drift-testbed list --tasks`
shows them with their versioned ids and defaults.
"""

from __future__ import annotations

import functools

from controller.errors import ConfigError
from controller.validation import short_repr
from drift_testbed.entry_points import load_group
from drift_testbed.tasks.api import TaskSpec

ENTRY_POINT_GROUP = "drift_testbed.tasks"
# the task a scenario of each kind has when it names none
DEFAULT_TASKS = {"drift": "drift", "convergence": "convergence"}


@functools.cache
def _specs() -> dict[str, TaskSpec]:
    group = load_group(ENTRY_POINT_GROUP, TaskSpec, "task")
    group.warn_broken()
    return group.loaded


def task_names() -> list[str]:
    return sorted(_specs())


def task_specs() -> list[TaskSpec]:
    return [_specs()[n] for n in task_names()]


def get_task_spec(name: str) -> TaskSpec:
    specs = _specs()
    if not isinstance(name, str) or name not in specs:
        raise ConfigError(f"unknown task {short_repr(name)} (registered: "
                          f"{', '.join(sorted(specs))}; a new install? pip install -e .)")
    return specs[name]
