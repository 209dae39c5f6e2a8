"""Compile-time variants of an MJCF car (MjSpec edits), and whole-vehicle mass properties.

A car model must follow the naming of models/mjcf/rwd_car (see its README): a
free-floating body `chassis` with site `cog`, corners fl/fr/rl/rr with bodies
`<c>_upright`, `<c>_wheel`, joints `<c>_suspension`, `<c>_spin` (+ `<c>_steer` at the
front), tyre geoms `<c>_tyre` touching the road through pairs `<c>_road`, hub sites
`<c>_hub`, actuators `fl_steer`, `fr_steer`, `motor`. Editing the spec instead of the
XML keeps every variant a pure function of (model name, MujocoPlantParams).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path

import numpy as np

from controller.errors import ConfigError
from controller.validation import short_repr
from drift_testbed.plants.mujoco.lazy import mujoco
from drift_testbed.plants.mujoco.params import MujocoPlantParams
from drift_testbed.resources import models_dir

FRONT = ("fl", "fr")
REAR = ("rl", "rr")
CORNERS = FRONT + REAR
CHASSIS = "chassis"


@functools.cache
def available_models() -> list[str]:
    return sorted(p.parent.name for p in models_dir().glob("*/scene.xml"))


def check_model_name(model_name: str) -> None:
    """A model is the name of a built-in car, never a path (a scenario file must not
    load an MJCF from anywhere on the machine)."""
    if model_name not in available_models():
        raise ConfigError(f"MujocoPlantParams.model: unknown MuJoCo model {short_repr(model_name)} "
                          f"(built-in: {', '.join(available_models())})")


def scene_path(model_name: str) -> Path:
    check_model_name(model_name)
    return models_dir() / model_name / "scene.xml"


def load_spec(model_name: str) -> mujoco.MjSpec:
    return mujoco.MjSpec.from_file(str(scene_path(model_name)))


@dataclasses.dataclass(frozen=True)
class MassProperties:
    """Whole-vehicle mass properties at the current pose (world frame)."""

    mass_kg: float
    cog_world_m: np.ndarray
    yaw_inertia_kgm2: float  # about the vertical axis through the CoG


def mass_properties(model: mujoco.MjModel, data: mujoco.MjData) -> MassProperties:
    """Mass, CoG and I_zz of the chassis subtree; needs data after mj_kinematics."""
    root = model.body(CHASSIS).id
    ids = [i for i in range(model.nbody) if _in_subtree(model, i, root)]
    mass = float(sum(model.body_mass[i] for i in ids))
    cog = sum(model.body_mass[i] * data.xipos[i] for i in ids) / mass
    izz = 0.0
    for i in ids:
        rot = data.ximat[i].reshape(3, 3)
        inertia = rot @ np.diag(model.body_inertia[i]) @ rot.T
        d = data.xipos[i] - cog
        izz += inertia[2, 2] + model.body_mass[i] * (d[0] ** 2 + d[1] ** 2)
    return MassProperties(mass, np.asarray(cog, dtype=float), float(izz))


def _in_subtree(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return False


def _design_properties(spec: mujoco.MjSpec) -> tuple[mujoco.MjModel, mujoco.MjData, MassProperties]:
    # qpos0 is the design pose (body positions as written), i.e. static ride height.
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return model, data, mass_properties(model, data)


def _car_bodies(spec: mujoco.MjSpec) -> list:
    out, stack = [], [spec.body(CHASSIS)]
    while stack:
        body = stack.pop()
        out.append(body)
        stack.extend(body.bodies)
    return out


def apply_variant(spec: mujoco.MjSpec, params: MujocoPlantParams) -> None:
    """Edit spec in place so the compiled car has the overrides of params."""
    if spec.body(CHASSIS) is None:
        raise ConfigError(f"model has no body {CHASSIS!r}")
    for body in _car_bodies(spec):
        body.mass = body.mass * params.mass_scale
        body.inertia = np.asarray(body.inertia) * params.mass_scale

    model, data, props = _design_properties(spec)
    chassis = spec.body(CHASSIS)
    chassis_id = model.body(CHASSIS).id
    m_s = float(model.body_mass[chassis_id])
    # CoG target in the chassis frame (the design pose has no rotation).
    origin = data.xpos[chassis_id]
    cog_local = props.cog_world_m - origin
    target = cog_local.copy()
    target[0] += params.cog_shift_m
    if params.cog_height_m is not None:
        target[2] = params.cog_height_m - origin[2]
    # Only the sprung mass moves, so it moves M/m_s times as far as the CoG.
    chassis.ipos = np.asarray(chassis.ipos) + (target - cog_local) * props.mass_kg / m_s
    spec.site("cog").pos = target

    model, data, shifted = _design_properties(spec)
    izz_target = props.yaw_inertia_kgm2 * params.yaw_inertia_scale
    inertia = np.asarray(chassis.inertia, dtype=float).copy()
    inertia[2] += izz_target - shifted.yaw_inertia_kgm2
    ixx, iyy, izz = inertia
    if min(inertia) <= 0 or ixx + iyy < izz or ixx + izz < iyy or iyy + izz < ixx:
        raise ConfigError(
            f"yaw_inertia_scale={params.yaw_inertia_scale} with mass_scale={params.mass_scale}"
            f" gives chassis inertia {inertia.round(1).tolist()} that violates the triangle"
            " inequality; choose a value nearer 1"
        )
    chassis.inertia = inertia

    _set_spring_preload(spec, model, params)
    _set_friction(spec, params)
    timeconst = 1.0 / (2.0 * math.pi * params.steering_bandwidth_hz)
    for corner in FRONT:
        act = spec.actuator(f"{corner}_steer")
        dynprm = np.asarray(act.dynprm, dtype=float).copy()
        dynprm[0] = timeconst
        act.dynprm = dynprm


def _set_spring_preload(spec: mujoco.MjSpec, model: mujoco.MjModel, params) -> None:
    """Put the static equilibrium of every suspension at qpos 0 (design ride height).

    The sprung mass (chassis only) is shared between the axles by lever rule; the
    unsprung corners rest on their tyres directly.
    """
    chassis = spec.body(CHASSIS)
    m_s = chassis.mass
    x_s = float(np.asarray(chassis.ipos)[0])
    x_f = float(np.mean([spec.body(f"{c}_upright").pos[0] for c in FRONT]))
    x_r = float(np.mean([spec.body(f"{c}_upright").pos[0] for c in REAR]))
    g = -float(model.opt.gravity[2])
    front_corner = m_s * g * (x_s - x_r) / (x_f - x_r) / 2.0
    rear_corner = m_s * g * (x_f - x_s) / (x_f - x_r) / 2.0
    for corners, load in ((FRONT, front_corner), (REAR, rear_corner)):
        for c in corners:
            joint = spec.joint(f"{c}_suspension")
            if joint.stiffness[0] <= 0:
                raise ConfigError(f"joint {c}_suspension needs a spring stiffness")
            # preload, not travel: the joint rests at q = 0 whatever the load
            springref = -load / joint.stiffness[0]
            joint.springref = springref


# The tyre of every car before the calibrated one (commit a9d0b4d): MuJoCo's default
# normal contact, impratio 10 against stick creep, a constant friction damping of 30 /s.
# Its cornering stiffness grows in proportion to speed and its sliding contacts chatter
# (docs/plants/mujoco.md);
# kept as tyre = "legacy" for mismatch studies.
LEGACY_TYRE = {"impratio": 10.0, "solref": (0.02, 1.0), "solimp": (0.9, 0.95, 0.001, 0.5, 2.0),
               "slip_decay_per_s": 30.0}


def _set_friction(spec: mujoco.MjSpec, params: MujocoPlantParams) -> None:
    # mu lives on the explicit tyre-road pairs <c>_road (both tangential entries)
    legacy = params.tyre == "legacy"
    if legacy:
        spec.option.impratio = LEGACY_TYRE["impratio"]
    for corners, axle in ((FRONT, params.front_friction_scale), (REAR, params.rear_friction_scale)):
        for c in corners:
            pair = spec.pair(f"{c}_road")
            if pair is None:
                raise ConfigError(f"model has no tyre-road contact pair {c}_road")
            friction = np.asarray(pair.friction, dtype=float).copy()
            friction[:2] *= params.friction_scale * axle
            pair.friction = friction
            if legacy:
                decay = params.tyre_slip_decay_per_s or LEGACY_TYRE["slip_decay_per_s"]
                pair.solref = LEGACY_TYRE["solref"]
                pair.solimp = LEGACY_TYRE["solimp"]
                # direct form (stiffness 0, damping): the friction reference a = -b v_slip
                pair.solreffriction = [-0.0, -decay]


def build_model(model_name: str, params: MujocoPlantParams | None = None) -> mujoco.MjModel:
    """Compile model_name with the compile-time overrides of params."""
    params = MujocoPlantParams() if params is None else params
    spec = load_spec(model_name)
    apply_variant(spec, params)
    try:
        return spec.compile()
    except ValueError as exc:
        raise ConfigError(f"model {model_name!r} does not compile: {exc}") from exc
