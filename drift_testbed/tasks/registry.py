"""Task registry: entry points of the group `drift_testbed.tasks`, each a TaskSpec.

A scenario picks one with `[task] name = "NAME"` (default: its kind's, DEFAULT_TASKS)
and may set that task's thresholds in the same table; `drift-testbed list --tasks`
shows them with their versioned ids and defaults. A task plug-in that fails to load is
a warning and is listed as broken, as for plants and controllers.
"""

from __future__ import annotations

import functools

from drift_testbed.entry_points import Group, load_group
from drift_testbed.tasks.api import TaskSpec

ENTRY_POINT_GROUP = "drift_testbed.tasks"
# the task a scenario of each kind has when it names none
DEFAULT_TASKS = {"drift": "drift", "convergence": "convergence"}


@functools.cache
def task_group() -> Group:
    """Every task entry point, loaded once per process (Group.loaded, .broken)."""
    return load_group(ENTRY_POINT_GROUP, TaskSpec, "task")


def task_names() -> list[str]:
    return task_group().names()


def task_specs() -> list[TaskSpec]:
    return task_group().objects()


def get_task_spec(name: str) -> TaskSpec:
    """The registered task `name`; ConfigError (one line) if unknown or broken."""
    return task_group().get(name)
