"""`drift-testbed list [--plants | --controllers | --tasks]`: built-in scenarios, registered
plants, controllers or tasks (plug-ins that failed to load are listed as broken)."""

from __future__ import annotations

import dataclasses

from drift_testbed.controllers import registry as controller_registry
from drift_testbed.plants import registry as plant_registry
from drift_testbed.scenario import builtin_scenarios, read_scenario_file
from drift_testbed.tasks import registry as task_registry

_INDENT = " " * 15


def register(sub) -> None:
    p = sub.add_parser("list", help="list the built-in scenarios (or --plants, --controllers)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--plants", action="store_true",
                       help="the registered plants, their capabilities and perturbations")
    group.add_argument("--controllers", action="store_true", help="the registered controllers")
    group.add_argument("--tasks", action="store_true",
                       help="the registered tasks, their versioned ids and default thresholds")
    p.set_defaults(func=main)


def _origin(group, name: str) -> str:
    """'' for a built-in, else the plug-in's distribution."""
    if group.built_in(name):
        return ""
    return f" [plug-in: {group.distributions.get(name) or 'unknown distribution'}]"


def _broken(group) -> None:
    for name, broken in sorted(group.broken.items()):
        print(f"{name:14s} BROKEN: {broken.describe(group.what)}")


def main(args) -> int:
    if args.plants:
        plants = plant_registry.plant_group()
        for name, spec in sorted(plants.loaded.items()):
            caps = ", ".join(spec.capabilities.names()) or "-"
            print(f"{spec.name:14s} {spec.description}{_origin(plants, name)}")
            print(f"{_INDENT}capabilities: {caps}")
            print(f"{_INDENT}perturbations: {', '.join(spec.supported_perturbations()) or '-'}")
            if spec.unmodelled_fields():
                print(f"{_INDENT}does not model (refused): "
                      f"{', '.join(spec.unmodelled_fields())}")
        _broken(plants)
        return 0
    if args.controllers:
        controllers = controller_registry.controller_group()
        for name, spec in sorted(controllers.loaded.items()):
            print(f"{spec.name:14s} {spec.description}{_origin(controllers, name)}")
        _broken(controllers)
        return 0
    if args.tasks:
        tasks = task_registry.task_group()
        for name, spec in sorted(tasks.loaded.items()):
            print(f"{spec.id:16s} {spec.description}{_origin(tasks, name)}")
            print(f"{_INDENT}judges kind: {', '.join(spec.kinds)}")
            for f in dataclasses.fields(spec.thresholds_class):
                print(f"{_INDENT}{f.name} = {f.default!r}")
        _broken(tasks)
        return 0
    for name, path in builtin_scenarios().items():
        data = read_scenario_file(path)
        plant = data.get("plant", {}).get("type", "mujoco")
        print(f"{name:24s} {data.get('kind', '?'):12s} {plant:13s} {data.get('description', '')}")
    return 0
