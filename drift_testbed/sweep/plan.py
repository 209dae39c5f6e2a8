"""Planning a sweep: `--vary` arguments and the fixed, seeded list of runs."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.metadata
import json
import math
import tomllib
from collections.abc import Iterable
from pathlib import Path

import casadi
import numpy as np

import controller
import drift_testbed
from controller.errors import ConfigError
from controller.validation import short_repr
from drift_testbed.plants import perturbations
from drift_testbed.resources import models_dir

# --- planning ---------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Vary:
    """One `--vary` argument: a perturbation name or dotted key and its values.

    kind: "grid" (values listed or start:stop:count; in Monte-Carlo one of them is
    drawn uniformly), "range" (lo..hi, Monte-Carlo only), "all" (every perturbation).
    """

    name: str
    kind: str
    values: tuple = ()
    low: float = math.nan
    high: float = math.nan


# A sweep of more runs than this is a typing error, not a study (10 000 paper-drift
# runs are about a day on two cores).
MAX_RUNS = 10_000


def _number(text: str, where: str):
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        raise ConfigError(f"--vary {where}: {short_repr(text.strip())} is not a number") from None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"--vary {where}: {short_repr(text.strip())} is not a number")
    if not math.isfinite(value):
        raise ConfigError(f"--vary {where}: {value!r} is not a finite number")
    return value


def parse_vary(text: str) -> Vary:
    """'key=a:b:n' (grid of n points), 'key=v1,v2,...', 'key=lo..hi', or 'key' alone
    (the perturbation's default range, Monte-Carlo only)."""
    shown = short_repr(text)
    if "=" not in text:
        name = text.strip()
        if name != "all":
            p = perturbations.get(name)
            return Vary(name, "range", low=p.default_range[0], high=p.default_range[1])
        return Vary("all", "all")
    name, spec = (s.strip() for s in text.split("=", 1))
    if not name:
        raise ConfigError(f"--vary {shown}: empty key")
    if "." not in name:
        perturbations.get(name)  # unknown names fail here, with the list of known ones
    if ".." in spec:
        lo, hi = spec.split("..", 1)
        low, high = float(_number(lo, shown)), float(_number(hi, shown))
        if not high >= low:
            raise ConfigError(f"--vary {shown}: range needs lo <= hi")
        return Vary(name, "range", low=low, high=high)
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise ConfigError(f"--vary {shown}: grid is start:stop:count")
        start, stop, count = (_number(p, shown) for p in parts)
        if not isinstance(count, int) or not 1 <= count <= MAX_RUNS:
            raise ConfigError(f"--vary {shown}: count must be an integer in [1, {MAX_RUNS}]")
        # rounded so 0.6:1.1:6 gives 0.7, not 0.7000000000000001, in ids and columns
        values = tuple(round(float(v), 12) for v in np.linspace(start, stop, count))
        return Vary(name, "grid", values=values)
    parts = spec.split(",")
    if not spec.strip():
        raise ConfigError(f"--vary {shown}: no values")
    if not all(v.strip() for v in parts):
        raise ConfigError(f"--vary {shown}: an empty value between commas")
    if len(parts) > MAX_RUNS:
        raise ConfigError(f"--vary {shown}: more than {MAX_RUNS} values")
    values = tuple(_number(v, shown) for v in parts)
    return Vary(name, "grid", values=values)


@dataclasses.dataclass(frozen=True)
class RunPlan:
    index: int
    run_id: str
    seed: int
    params: dict  # varied name -> value
    overrides: tuple[str, ...]  # everything applied to the scenario, in order
    # scenario fields given as data, set after the overrides (a population's driver)
    scenario_patch: dict | None = None


@functools.cache
def code_fingerprint() -> str:
    """A hash of what else determines a run: this project's code (controller and
    drift_testbed sources), its MJCF models and the versions of the simulators and
    solvers. Part of every run id, so that resuming a sweep after the code, a model or
    a dependency changed recomputes its runs instead of reusing stale results."""
    # the installed mujoco's version without importing it (its bindings and renderer)
    h = hashlib.sha1(f"{casadi.__version__} {importlib.metadata.version('mujoco')}".encode())
    roots = [Path(controller.__file__).parent, Path(drift_testbed.__file__).parent,
             models_dir()]
    for root in roots:
        for f in sorted(root.rglob("*")):
            if f.suffix in (".py", ".xml", ".toml") and "__pycache__" not in f.parts:
                h.update(str(f.relative_to(root)).encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:12]


def run_id_of(index: int, scenario_text: str, overrides: Iterable[str], plant: str,
              tag: str = "", scenario_patch: dict | None = None) -> str:
    """'<index>-[<tag>-]<hash>'. The id hashes what determines the run, so resuming into a
    DIR whose sweep (or scenario file, plant, or code) changed recomputes instead of
    reusing stale results; tag names a run's role (e.g. "oracle")."""
    what = [scenario_text, list(overrides), plant, code_fingerprint()]
    if scenario_patch is not None:
        what.append(scenario_patch)
    h = hashlib.sha1(json.dumps(what).encode()).hexdigest()
    return f"{index:04d}-{tag + '-' if tag else ''}{h[:10]}"


def expand_all(varies: list[Vary], plant_spec) -> list[Vary]:
    """`--vary all` replaced by every perturbation the plant (a PlantSpec) supports."""
    out = []
    for v in varies:
        if v.kind == "all":
            out.extend(Vary(p.name, "range", low=p.default_range[0], high=p.default_range[1])
                       for p in perturbations.for_plant(plant_spec))
        else:
            out.append(v)
    names = [v.name for v in out]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ConfigError(f"--vary: {sorted(dup)[0]} given more than once")
    # two names for one field (a perturbation and its dotted key, e.g. friction and
    # plant.friction_scale): the later would win while the results list both
    targets: dict[str, str] = {}
    for v in out:
        sample = v.low if v.kind == "range" else v.values[0]
        for ov in perturbations.overrides_for(v.name, sample, plant_spec):
            key = ov.split("=", 1)[0]
            if key in targets:
                raise ConfigError(f"--vary: {targets[key]} and {v.name} both set {key}")
            targets[key] = v.name
    return out


def plan_runs(scenario_text: str, plant_spec, varies: list[Vary],
              base_overrides: list[str], samples: int | None, seed: int | None,
              scenario_seed: int) -> list[RunPlan]:
    """The runs of a sweep, in a fixed order.

    Grid (samples None): the Cartesian product of the values, first --vary slowest;
    every run uses the same seed (--seed, else the scenario's), so grid points differ
    only in the varied parameters (common random numbers).
    Monte-Carlo (samples N): draw i uses its own generator default_rng([seed, i]) for
    its values (in --vary order) and its plant seed, so draw i is the same whatever N
    is: a larger N extends an earlier sweep, and resuming reuses its runs.
    """
    varies = expand_all(varies, plant_spec)
    if samples is None:
        bad = [v.name for v in varies if v.kind == "range"]
        if bad:
            raise ConfigError(f"--vary {bad[0]}: a range (lo..hi or a bare name) needs "
                              "--samples N (Monte-Carlo)")
        grids = [v.values for v in varies]
        runs = math.prod(len(g) for g in grids)
        if runs > MAX_RUNS:
            raise ConfigError(f"--vary: the grid has {runs} runs, more than {MAX_RUNS}")
        combos = [dict(zip([v.name for v in varies], c, strict=True))
                  for c in _product(grids)]
        run_seeds = [scenario_seed if seed is None else seed] * len(combos)
    else:
        if not 1 <= samples <= MAX_RUNS:
            raise ConfigError(f"--samples: must be in [1, {MAX_RUNS}]")
        if not varies:
            raise ConfigError("--samples needs at least one --vary")
        base = 0 if seed is None else seed
        combos, run_seeds = [], []
        for i in range(samples):
            rng = np.random.default_rng([base, i])
            draw = {}
            for v in varies:
                if v.kind == "range":
                    draw[v.name] = float(rng.uniform(v.low, v.high))
                else:  # a listed set of values: uniform choice in Monte-Carlo
                    draw[v.name] = v.values[int(rng.integers(len(v.values)))]
            combos.append(draw)
            run_seeds.append(int(rng.integers(2**31 - 1)))
    plans = []
    for i, (params, s) in enumerate(zip(combos, run_seeds, strict=True)):
        ov = list(base_overrides)
        for name, value in params.items():
            ov.extend(perturbations.overrides_for(name, value, plant_spec))
        ov.append(f"seed={s}")  # the scenario seed reaches the plant (registry build)
        plans.append(RunPlan(i, run_id_of(i, scenario_text, ov, plant_spec.name), s, params,
                             tuple(ov)))
    return plans


def _product(lists):
    if not lists:
        return [()]
    out = [()]
    for values in lists:
        out = [c + (v,) for c in out for v in values]
    return out
