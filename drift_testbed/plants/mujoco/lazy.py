"""`mujoco`, imported on its first use instead of at import.

Every process that registers the plants imports this package (the registry loads each
plant's entry point to list it), and `import mujoco` (its bindings and their GLFW
rendering context) costs about 0.08 CPU s of a short run's 0.8 s, paid by every CLI
command, sweep worker and test subprocess even when no MuJoCo plant is built. The
plant's modules take `mujoco` from here: a stand-in module that imports the real one
on the first attribute asked for and then holds all of its attributes, so that later
lookups are plain module lookups. Threads that ask at once are safe: the import itself
is (importlib's per-module lock).
"""

from __future__ import annotations

import importlib
import types


def _on_first_use(name: str) -> types.ModuleType:
    stand_in = types.ModuleType(name)

    def load(attr: str):
        # a module's __getattr__ (PEP 562) is only asked for names it does not hold yet
        module = importlib.import_module(name)
        stand_in.__dict__.update(module.__dict__)
        return getattr(module, attr)

    stand_in.__getattr__ = load
    return stand_in


mujoco = _on_first_use("mujoco")
