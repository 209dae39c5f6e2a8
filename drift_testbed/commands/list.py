"""`drift-testbed list`: the built-in scenarios."""

from __future__ import annotations

import tomllib

from drift_testbed.scenario import builtin_scenarios


def register(sub) -> None:
    p = sub.add_parser("list", help="list the built-in scenarios")
    p.set_defaults(func=main)


def main(args) -> int:
    for name, path in builtin_scenarios().items():
        data = tomllib.loads(path.read_text())
        plant = data.get("plant", {}).get("type", "mujoco")
        print(f"{name:24s} {data.get('kind', '?'):12s} {plant:13s} {data.get('description', '')}")
    return 0
