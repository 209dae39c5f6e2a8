"""The high-fidelity plant: an MJCF rear-wheel-drive car stepped by MuJoCo at 1 kHz.

What the wrapper adds on top of the MJCF model (models/mjcf/<name>/README.md):
- steer-by-wire: the road-wheel command is delayed (optional), rate limited, then
  split into left/right angles by Ackermann geometry and sent to the two steering
  position servos (whose first-order filter sets the bandwidth);
- the calibrated tyre (tyre = "calibrated", tyre.py): before each step the friction
  damping of the four tyre-road pairs is rescheduled with speed, so the cornering
  stiffness is Table I's at every speed; after each step the tyre contacts are counted
  (contact_coverage());
- drive-by-wire: each step the motor torque is MotorParams.motor_torque_nm(throttle,
  measured motor speed) x motor_torque_scale, the same map as the controller's;
- aerodynamic drag at the CoG;
- measure() with optional latency and white noise (seeded, so deterministic).

The accessors read the current MuJoCo state (qpos/qvel), not the MJCF sensors: those
are evaluated before the integration of the last step, i.e. 1 ms old.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import casadi as ca
import numpy as np

from controller.compiled import BufferedFunction, CompilerUnavailable
from controller.errors import ConfigError, StateError
from controller.vehicle import MotorParams, VehicleParams
from drift_testbed.plants.api import PlanarState, Plant, PlantCapabilities, WheelData
from drift_testbed.plants.common import FrictionStep, finite_command
from drift_testbed.plants.mujoco import stepping as cs
from drift_testbed.plants.mujoco import wheels as cw
from drift_testbed.plants.mujoco.lazy import mujoco
from drift_testbed.plants.mujoco.params import MujocoPlantParams
from drift_testbed.plants.mujoco.tyre import ContactCounter, TyreSchedule
from drift_testbed.plants.mujoco.variants import CHASSIS, CORNERS, FRONT, REAR, build_model
from drift_testbed.plants.sensors import DelayedNoisySensor

SETTLE_S = 1.0
# plant steps per compiled call when the delayed sensor needs every step's state
SNAPSHOT_ROWS = 100


@functools.cache
def _warning_names() -> dict[int, str]:
    """{mjtWarning value: short name} (built on first use: mujoco loads lazily)."""
    return {int(value): name.removeprefix("mjWARN_").lower()
            for name, value in mujoco.mjtWarning.__members__.items()
            if name.startswith("mjWARN_")}


def yaw_quaternion(yaw: float) -> np.ndarray:
    """MuJoCo's (w, x, y, z) quaternion of a rotation by `yaw` about the vertical."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, a, b)
    return out


def _quat_mat(q: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, q)
    return out.reshape(3, 3)


class MujocoPlant(Plant):
    """MuJoCo car loaded by model name (params.model: a folder of models/mjcf with a
    scene.xml). The car keeps its own (nominal) motor map: the scenario's [vehicle]
    section is the controller's model, and the mismatch between the two is the point."""

    capabilities = PlantCapabilities(mjcf_geometry=True, wheel_data=True, contact_coverage=True,
                                     friction_step=True)

    def __init__(
        self,
        params: MujocoPlantParams | None = None,
        *,
        vehicle: VehicleParams | None = None,
        seed: int = 0,
        motor: MotorParams | None = None,
    ) -> None:
        self.params = MujocoPlantParams() if params is None else params
        if not isinstance(self.params, MujocoPlantParams):
            raise ConfigError(f"MujocoPlant: params must be MujocoPlantParams, got {params!r}")
        model_name = self.params.model
        del vehicle  # the car is the MJCF model, not the controller's [vehicle]
        self.motor = MotorParams() if motor is None else motor
        # the legacy tyre is a different plant for mismatch studies: say so in run outputs
        legacy = self.params.tyre == "legacy"
        self.label = f"mujoco:{model_name}" + (":legacy-tyre" if legacy else "")
        self.model_name = model_name
        self.model = build_model(model_name, self.params)
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)
        self.timestep_s = float(self.model.opt.timestep)
        m = self.model
        if abs(self.timestep_s - 1e-3) > 1e-12:
            raise ConfigError(f"{model_name}: timestep must be 0.001 s, got {self.timestep_s}")

        self._chassis = m.body(CHASSIS).id
        self._cog_local = np.array(m.site("cog").pos)
        self._cog_local_floats = self._cog_local.tolist()
        self._steer_act = [m.actuator(f"{c}_steer").id for c in FRONT]
        self._steer_qpos = [m.jnt_qposadr[m.joint(f"{c}_steer").id] for c in FRONT]
        self._steer_act_state = [m.actuator_actadr[i] for i in self._steer_act]
        self._motor_act = m.actuator("motor").id
        self._gear = float(m.actuator_gear[self._motor_act, 0])
        self._spin_dof = [m.jnt_dofadr[m.joint(f"{c}_spin").id] for c in CORNERS]
        self._spin_dofs = np.array(self._spin_dof)
        self._susp_qpos = [m.jnt_qposadr[m.joint(f"{c}_suspension").id] for c in CORNERS]
        self._hub_site = [m.site(f"{c}_hub").id for c in CORNERS]
        self._hub_sites = np.array(self._hub_site)
        self._hub_velocity = np.zeros((4, 6))
        self._geom_tyre = {m.geom(f"{c}_tyre").id: k for k, c in enumerate(CORNERS)}
        self._contact_force = np.zeros(6)
        up = {c: np.array(m.body_pos[m.body(f"{c}_upright").id]) for c in CORNERS}
        self.wheelbase_m = float(
            np.mean([up[c][0] for c in FRONT]) - np.mean([up[c][0] for c in REAR])
        )
        self.track_width_m = float(up["fl"][1] - up["fr"][1])
        self.wheel_radius_m = float(m.geom_size[m.geom("rl_tyre").id, 0])
        self._steer_limit = float(m.actuator_ctrlrange[self._steer_act[0], 1])

        # The throttle map itself, as a compiled CasADi function called through a
        # buffer: the same expression as the controller's, ~1 us per evaluation.
        th, w = ca.SX.sym("throttle"), ca.SX.sym("speed")
        self._torque_fn = ca.Function("motor_torque", [th, w], [self.motor.motor_torque_nm(th, w)])
        self._torque_in = np.zeros(2)
        self._torque_out = np.zeros(1)
        # kept: its CasADi buffer must outlive the bare call taken from it
        self._torque_map = BufferedFunction(
            self._torque_fn, [self._torque_in[0:1], self._torque_in[1:2]], [self._torque_out])
        self._torque_eval = self._torque_map.evaluate

        self._drag_k = 0.5 * self.params.air_density_kgpm3 * self.params.drag_area_m2
        self._delay_steps = int(round(self.params.steering_delay_s / self.timestep_s))
        self._sensor = DelayedNoisySensor(self.params, self.timestep_s, seed)
        self._friction_step = FrictionStep(self.params)
        self._tyre_pairs = [m.pair(f"{c}_road").id for c in CORNERS]
        self._pair_friction = np.array(m.pair_friction[self._tyre_pairs])
        self._contacts = ContactCounter(m, self.data)
        self.tyre: TyreSchedule | None = None
        self._warnings = np.zeros_like(self._warning_count())  # none allowed while settling
        self._warning_total = 0
        self._warning_numbers = self.data.warning.number  # a view into the MjData
        self._settle()
        if self.params.tyre == "calibrated":
            self.tyre = TyreSchedule(m, self.data, self.rolling_radius_m)
        self._compiled = self._bind_steps()
        self._compiled_wheels = self._bind_wheel_data()
        self._version = 0  # of the state: counts resets and steps (_kinematics)
        self._kinematics_key = None
        self.reset(PlanarState(speed_mps=0.0))

    def _bind_steps(self) -> cs.CompiledSteps | None:
        """The actuator state both stepping paths share (st: commands, rate-limited steer,
        torque, delay ring), and the compiled path bound to it (None: no C compiler)."""
        m, d = self.model, self.data
        st = self._st = np.zeros(cs.N_ST)
        st[cs.ST_MAX_RATE_STEP] = self.params.steering_rate_limit_radps * self.timestep_s
        st[cs.ST_HALF_TRACK_RATIO] = self.track_width_m / (2.0 * self.wheelbase_m)
        st[cs.ST_TORQUE_SCALE] = self.params.motor_torque_scale
        st[cs.ST_DRAG_K] = self._drag_k
        self._delay_ring = np.zeros(max(self._delay_steps, 1))
        self._snapshots = np.zeros((SNAPSHOT_ROWS, cs.SNAPSHOT))
        tyre = self.tyre
        if tyre is not None:
            st[cs.ST_INV_MAX_SLIP] = tyre._inv_max_slip
            st[cs.ST_MIN_SPEED] = tyre._min_speed
        iv = self._iv = np.zeros(cs.N_IV, dtype=np.intc)
        iv[[cs.IV_STEER_L, cs.IV_STEER_R]] = self._steer_act
        iv[cs.IV_MOTOR] = self._motor_act
        iv[cs.IV_CONTACT] = self._contacts.sensor_adr
        iv[cs.IV_DELAY] = self._delay_steps
        iv[cs.IV_DRAG] = bool(self._drag_k)
        iv[cs.IV_SNAPSHOT] = self._sensor.delayed
        iv[cs.IV_TYRE] = tyre is not None
        if tyre is not None:
            iv[[cs.IV_HUB, cs.IV_SPIN, cs.IV_PAIR0]] = tyre.hub_adr, tyre.spin_adr, tyre.pair0
        tyre_k = np.array(tyre.k) if tyre is not None else np.zeros(4)
        radius = np.array(tyre._radius) if tyre is not None else np.zeros(4)
        solref = m.pair_solreffriction
        if not solref.flags.c_contiguous or solref.shape[1] != 2:
            return None
        ptrs = [d.qpos, d.qvel, d.ctrl, d.xfrc_applied[self._chassis], d.actuator_velocity,
                d.sensordata, solref, self._contacts.touched, self._delay_ring,
                self._snapshots, tyre_k, radius]
        # the delayed sensor's [V, beta, r] of the snapshot rows: in C where compiled
        self._snapshot_truth = lambda k: self._truth_rows(self._snapshots[:k])
        try:
            steps = cs.CompiledSteps(self._torque_fn, m, d, ptrs, iv, st)
        except (CompilerUnavailable, OSError, AttributeError):
            return None  # the Python steps give the same trajectory, only slower
        self._snapshot_truth = steps.truth_rows(self._snapshots, self._cog_local,
                                                np.zeros((SNAPSHOT_ROWS, 3)))
        return steps

    def _bind_wheel_data(self) -> cw.CompiledWheelData | None:
        """wheel_data() in C (None: no compiler or no MuJoCo headers: the Python runs)."""
        try:
            return cw.CompiledWheelData(self.model, self.data, self._scratch, self._hub_site,
                                     self._spin_dof, self._geom_tyre, self._rolling_radius)
        except (CompilerUnavailable, OSError, AttributeError):
            return None  # the Python gives the same numbers, only slower

    # --- set-up -----------------------------------------------------------------
    def _settle(self) -> None:
        """Let the car come to rest once; reset() reuses the settled suspension pose."""
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        mujoco.mj_step(m, d, nstep=int(SETTLE_S / self.timestep_s))
        self._check("settling at rest")
        self._settled_z = float(d.qpos[2])
        self._settled_tilt = np.array(d.qpos[3:7])
        self._settled_susp = np.array([d.qpos[i] for i in self._susp_qpos])
        # Rolling radius = hub height over the road when loaded (tyre deflection ~1 mm).
        wheel_z = [d.xpos[m.body(f"{c}_wheel").id][2] for c in CORNERS]
        self.rolling_radius_m = np.array(wheel_z)
        self._rolling_radius = self.rolling_radius_m.tolist()
        self._settled_loads = self._normal_loads()
        self._settled_cog_z = float(d.site("cog").xpos[2])

    # --- Plant interface --------------------------------------------------------
    def reset(self, state: PlanarState) -> None:
        m, d = self.model, self.data
        values = [getattr(state, f.name) for f in dataclasses.fields(state)]
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
            raise StateError(f"MujocoPlant.reset: non-finite or non-numeric state {state}")
        mujoco.mj_resetData(m, d)
        self._version += 1
        self._friction_step.reset()
        m.pair_friction[self._tyre_pairs] = self._pair_friction
        yaw = state.heading_rad
        quat = _quat_mul(yaw_quaternion(yaw), self._settled_tilt)
        rot = _quat_mat(quat)
        cog_offset = rot @ self._cog_local
        d.qpos[0:3] = [state.x_m - cog_offset[0], state.y_m - cog_offset[1], self._settled_z]
        d.qpos[3:7] = quat
        for adr, q in zip(self._susp_qpos, self._settled_susp, strict=True):
            d.qpos[adr] = q
        delta = float(np.clip(state.road_wheel_angle_rad, -self._steer_limit, self._steer_limit))
        angles = self._ackermann(delta)
        for k in range(2):
            d.qpos[self._steer_qpos[k]] = angles[k]
            d.act[self._steer_act_state[k]] = angles[k]
            d.ctrl[self._steer_act[k]] = angles[k]

        v_cog = np.array(
            [
                state.speed_mps * math.cos(state.sideslip_rad + yaw),
                state.speed_mps * math.sin(state.sideslip_rad + yaw),
                0.0,
            ]
        )
        omega_world = np.array([0.0, 0.0, state.yaw_rate_radps])
        d.qvel[0:3] = v_cog - np.cross(omega_world, cog_offset)
        d.qvel[3:6] = rot.T @ omega_world  # free-joint angular velocity is body-local
        mujoco.mj_kinematics(m, d)
        cog_world = d.qpos[0:3] + cog_offset
        for k, c in enumerate(CORNERS):
            hub = d.site_xpos[self._hub_site[k]]
            v_hub = v_cog + np.cross(omega_world, hub - cog_world)
            wheel_yaw = yaw + (angles[k] if c in FRONT else 0.0)
            v_long = v_hub[0] * math.cos(wheel_yaw) + v_hub[1] * math.sin(wheel_yaw)
            d.qvel[self._spin_dof[k]] = v_long / self.rolling_radius_m[k]
        mujoco.mj_forward(m, d)

        st = self._st
        st[[cs.ST_STEER_CMD, cs.ST_STEER_RL, cs.ST_THROTTLE, cs.ST_TORQUE,
            cs.ST_DELAY_HEAD]] = delta, delta, 0.0, 0.0, 0.0
        self._delay_ring[:] = delta
        self._warnings = self._warning_count()
        self._warning_total = int(self._warnings.sum())
        self._sensor.reset(self._truth())
        self._contacts.reset()
        if self.tyre is not None:
            self.tyre.update()
        self._check("reset")

    def apply(self, road_wheel_angle_rad: float, throttle_pct: float) -> None:
        delta, tau = finite_command("MujocoPlant", road_wheel_angle_rad, throttle_pct)
        self._st[cs.ST_STEER_CMD] = min(max(delta, -self._steer_limit), self._steer_limit)
        self._st[cs.ST_THROTTLE] = min(max(tau, -100.0), 100.0)

    def step(self, n: int = 1) -> None:
        if self._friction_step.due(self.time_s):
            # the tyre-road mu lives on the pairs (both tangential entries)
            self.model.pair_friction[self._tyre_pairs, :2] *= self.params.friction_step_scale
        self._version += 1
        if self._compiled is None:
            self._step_python(n)
        elif not self._sensor.delayed:
            self._compiled(n)
            self._contacts.steps += n
        else:  # the delayed sensor records the state of every step: in blocks of rows
            done = 0
            while done < n:
                k = min(n - done, SNAPSHOT_ROWS)
                self._compiled(k)
                self._contacts.steps += k
                for truth in self._snapshot_truth(k):
                    self._sensor.record(truth)
                done += k
        self._check("step")

    def _step_python(self, n: int) -> None:
        """The steps in Python: the reference the compiled steps (stepping.py) reproduce
        bit for bit, and their fallback."""
        m, d = self.model, self.data
        st = self._st
        max_rate_step = st[cs.ST_MAX_RATE_STEP]
        scale = st[cs.ST_TORQUE_SCALE]
        half = st[cs.ST_HALF_TRACK_RATIO]
        chassis, motor = self._chassis, self._motor_act
        qvel, ctrl, xfrc = d.qvel, d.ctrl, d.xfrc_applied
        act_vel = d.actuator_velocity
        tin, tout, teval = self._torque_in, self._torque_out, self._torque_eval
        delayed = self._sensor.delayed
        tyre, contacts = self.tyre, self._contacts
        ring, n_delay = self._delay_ring, self._delay_steps
        steer_rl = float(st[cs.ST_STEER_RL])
        for _ in range(n):
            target = float(st[cs.ST_STEER_CMD])
            if n_delay:  # the oldest command out, this one in
                head = int(st[cs.ST_DELAY_HEAD])
                target, ring[head] = float(ring[head]), target
                st[cs.ST_DELAY_HEAD] = (head + 1) % n_delay
            change = min(max(target - steer_rl, -max_rate_step), max_rate_step)
            steer_rl += change
            if change != 0.0:
                left, right = self._ackermann(steer_rl, half)
                ctrl[self._steer_act[0]] = left
                ctrl[self._steer_act[1]] = right
            # actuator_velocity = gear x diff-carrier speed = motor speed (last forward pass)
            tin[0] = st[cs.ST_THROTTLE]
            tin[1] = act_vel[motor]
            teval()
            st[cs.ST_TORQUE] = tout[0] * scale
            ctrl[motor] = st[cs.ST_TORQUE]
            if self._drag_k:
                vx, vy = qvel[0], qvel[1]
                k = -self._drag_k * math.hypot(vx, vy)
                xfrc[chassis, 0] = k * vx
                xfrc[chassis, 1] = k * vy
            if tyre is not None:
                tyre.update()
            mujoco.mj_step(m, d)
            contacts.count()
            if delayed:
                self._sensor.record(self._truth())
        st[cs.ST_STEER_RL] = steer_rl

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def _body_velocity(self, quat=None, qvel=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rotation, CoG velocity in body frame, angular velocity in body frame) of the
        current state, or of the free joint's orientation `quat` and velocities `qvel`."""
        d = self.data
        quat = d.qpos[3:7] if quat is None else quat
        qvel = d.qvel if qvel is None else qvel
        rot = _quat_mat(quat)
        omega = np.array(qvel[3:6])
        v_origin_body = rot.T @ qvel[0:3]
        # omega x c written out: np.cross costs ~80 us a call, this runs every sample
        w, c = omega, self._cog_local
        return rot, v_origin_body + np.array([w[1] * c[2] - w[2] * c[1],
                                              w[2] * c[0] - w[0] * c[2],
                                              w[0] * c[1] - w[1] * c[0]]), omega

    def _kinematics(self) -> tuple[np.ndarray, float, float, float]:
        """(rotation, body-frame CoG vx, vy, yaw rate) of the current state, computed once
        per state: the loop asks for it up to five times a sample (measure, speed,
        sideslip, position, heading). The state changes in step() and reset() (the
        version) or by MuJoCo calls from outside, which advance the time. The velocity
        is _body_velocity()'s in Python floats: rot^T v as numpy's product of a transposed
        3 x 3 sums it (the same bits, tests/test_fast_paths.py), at ~4 us instead of
        ~15 us of numpy calls on 3-vectors."""
        d = self.data
        key = (self._version, float(d.time))
        if self._kinematics_key != key:
            rot = _quat_mat(d.qpos[3:7])
            r = rot.ravel().tolist()
            q0, q1, q2, w0, w1, w2 = d.qvel[0:6].tolist()
            c0, c1, c2 = self._cog_local_floats
            vx = (r[0] * q0 + r[3] * q1 + r[6] * q2) + (w1 * c2 - w2 * c1)
            vy = (r[1] * q0 + r[4] * q1 + r[7] * q2) + (w2 * c0 - w0 * c2)
            self._kinematics_value = (rot, vx, vy, w2)
            self._kinematics_key = key
        return self._kinematics_value

    def _truth(self, quat=None, qvel=None) -> np.ndarray:
        if quat is None:
            _, vx, vy, r = self._kinematics()
            return np.array([math.hypot(vx, vy), math.atan2(vy, vx), r])
        _, v, omega = self._body_velocity(quat, qvel)
        return np.array([math.hypot(v[0], v[1]), math.atan2(v[1], v[0]), omega[2]])

    def _truth_rows(self, rows: np.ndarray) -> np.ndarray:
        """_truth() of many states at once (rows: orientation qpos[3:7] and qvel[0:6] per
        step, stepping.SNAPSHOT): the same operations, elementwise over the rows (the
        matrix-vector product written as its sums; tests/test_mujoco_stepping.py checks
        the delayed sensor against the step-by-step Python path bit for bit)."""
        rot = np.array([_quat_mat(q) for q in rows[:, :4]])
        vel, w, c = rows[:, 4:7], rows[:, 7:10], self._cog_local
        vx = rot[:, 0, 0] * vel[:, 0] + rot[:, 1, 0] * vel[:, 1] + rot[:, 2, 0] * vel[:, 2]
        vy = rot[:, 0, 1] * vel[:, 0] + rot[:, 1, 1] * vel[:, 1] + rot[:, 2, 1] * vel[:, 2]
        vx = vx + (w[:, 1] * c[2] - w[:, 2] * c[1])
        vy = vy + (w[:, 2] * c[0] - w[:, 0] * c[2])
        return np.array([[math.hypot(a, b), math.atan2(b, a), r]  # CPython's rounding
                         for a, b, r in zip(vx.tolist(), vy.tolist(), w[:, 2].tolist(),
                                            strict=True)])

    def speed_mps(self) -> float:
        _, vx, vy, _ = self._kinematics()
        return math.hypot(vx, vy)

    def sideslip_rad(self) -> float:
        _, vx, vy, _ = self._kinematics()
        return math.atan2(vy, vx)

    def yaw_rate_radps(self) -> float:
        return float(self.data.qvel[5])

    def position_m(self) -> np.ndarray:
        rot = self._kinematics()[0]
        return np.array(self.data.qpos[0:2] + (rot @ self._cog_local)[:2])

    def heading_rad(self) -> float:
        rot = self._kinematics()[0]
        return math.atan2(rot[1, 0], rot[0, 0])

    def road_wheel_angle_rad(self) -> float:
        left, right = (float(self.data.qpos[i]) for i in self._steer_qpos)
        return self._ackermann_inverse(left, right)

    def measure(self) -> np.ndarray:
        """[V, beta, r] as the controller sees them: latency_s old, plus noise."""
        return self._sensor.read(self._truth())

    def logged_truth(self) -> tuple[float, float, float, float, float, float]:
        """Plant.logged_truth in one pass over the kinematics: position_m, heading_rad,
        road_wheel_angle_rad, speed_mps and sideslip_rad's own operations."""
        rot, vx, vy, _ = self._kinematics()
        xy = self.data.qpos[0:2] + (rot @ self._cog_local)[:2]
        left, right = (float(self.data.qpos[i]) for i in self._steer_qpos)
        return (float(xy[0]), float(xy[1]), math.atan2(rot[1, 0], rot[0, 0]),
                self._ackermann_inverse(left, right), math.hypot(vx, vy), math.atan2(vy, vx))

    # --- extra accessors ----------------------------------------------------------
    def throttle_pct(self) -> float:
        return float(self._st[cs.ST_THROTTLE])

    def motor_torque_nm(self) -> float:
        """Motor torque applied during the last step (before the 9:1 gear)."""
        return float(self._st[cs.ST_TORQUE])

    def motor_speed_radps(self) -> float:
        d = self.data
        rear = [d.qvel[self._spin_dof[k]] for k in (2, 3)]
        return float(np.mean(rear) * self._gear)

    def contact_coverage(self) -> dict[str, float]:
        """Share of the plant steps since reset() on which each tyre touched the road."""
        return self._contacts.coverage()

    def wheel_spin_radps(self) -> np.ndarray:
        return np.array([self.data.qvel[i] for i in self._spin_dof])

    @property
    def mj_model(self) -> mujoco.MjModel:
        return self.model

    def qpos(self) -> np.ndarray:
        return np.array(self.data.qpos)

    def wheel_data(self) -> WheelData:
        """Per-wheel slips, loads and contact forces at the current state, in road-plane
        wheel frames: x = the wheel's heading projected on the road, z = road normal (the
        load is the road-normal force, so |F_xy| <= mu F_z holds exactly; the chassis
        frame would mix in up to 4 deg of roll).

        Computed on a private copy of the state: mj_forward on the plant's own data
        would refresh derived quantities (the actuator velocity the motor map reads
        on the next step) and so change the run.
        """
        fast = self._compiled_wheels
        if fast is None:
            return self._wheel_data_python()
        rows = fast()
        return WheelData(
            names=CORNERS, axles=("front", "front", "rear", "rear"),
            slip_ratio=rows[cw.ROW_KAPPA], slip_angle_rad=rows[cw.ROW_ALPHA],
            normal_load_n=rows[cw.ROW_LOAD], longitudinal_force_n=rows[cw.ROW_FX],
            lateral_force_n=rows[cw.ROW_FY], in_contact=rows[cw.ROW_TOUCHING] != 0.0)

    def _wheel_data_python(self) -> WheelData:
        """wheel_data() in Python: the reference of the compiled one (wheels.py)."""
        m, src = self.model, self.data
        d = self._scratch
        for name in ("qpos", "qvel", "act", "ctrl", "qacc_warmstart", "xfrc_applied"):
            getattr(d, name)[:] = getattr(src, name)
        d.time = src.time
        mujoco.mj_forward(m, d)
        # Python floats over the four wheels and the few contacts: on arrays this small
        # numpy's per-call cost (~1 us an operation) is the whole cost. The operations are
        # the per-wheel formulas' (np.linalg.norm of a 2-vector is sqrt(x x + y y), a
        # 3 x 3 product its sums in order): the same numbers bit for bit
        # (tests/test_fast_paths.py)
        xmat = d.site_xmat[self._hub_sites].tolist()
        vel = self._hub_velocity
        for k, site in enumerate(self._hub_site):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site, vel[k], 0)
        spins = d.qvel[self._spin_dofs].tolist()
        heading, kappa, alpha = [], [], []
        for xm, v, spin, radius in zip(xmat, vel.tolist(), spins, self._rolling_radius,
                                       strict=True):
            ax, ay = xm[0], xm[3]  # the hub frame's x axis on the road plane
            norm = math.sqrt(ax * ax + ay * ay)
            hx, hy = ax / norm, ay / norm
            heading.append((hx, hy))
            vx = v[3] * hx + v[4] * hy
            vy = -v[3] * hy + v[4] * hx
            kappa.append((spin * radius - vx) / max(abs(vx), 0.5))
            alpha.append(-math.atan2(vy, abs(vx)))
        world, touching = self._tyre_contacts(d, world_frame=True)
        fx, fy = [], []
        for (hx, hy), (wx, wy, _) in zip(heading, world.tolist(), strict=True):
            fx.append(hx * wx + hy * wy)
            fy.append(-hy * wx + hx * wy)
        return WheelData(
            names=CORNERS, axles=("front", "front", "rear", "rear"),
            slip_ratio=np.array(kappa), slip_angle_rad=np.array(alpha),
            normal_load_n=world[:, 2], longitudinal_force_n=np.array(fx),
            lateral_force_n=np.array(fy), in_contact=touching)

    def tyre_forces_body(self) -> np.ndarray:
        """Road force on each tyre (rows fl, fr, rl, rr) in the chassis frame, N."""
        return self._tyre_contacts(self.data)[0]

    def _tyre_contacts(self, d: mujoco.MjData, world_frame: bool = False
                       ) -> tuple[np.ndarray, np.ndarray]:
        """(road force on each tyre (4, 3) in the chassis (or world) frame, tyre in contact)."""
        m = self.model
        out = [[0.0, 0.0, 0.0] for _ in range(4)]
        touching = np.zeros(4, bool)
        n = d.ncon
        if n:
            # the contacts as lists: no MjContact object per contact
            geoms, frames = d.contact.geom.tolist(), d.contact.frame.tolist()
            rot_t = None if world_frame else _quat_mat(d.qpos[3:7]).T
            f6 = self._contact_force
            tyre_of = self._geom_tyre
            for i in range(n):
                for side in (0, 1):
                    k = tyre_of.get(geoms[i][side])
                    if k is None:
                        continue
                    touching[k] = True
                    mujoco.mj_contactForce(m, d, i, f6)
                    f0, f1, f2 = f6[:3].tolist()
                    c = frames[i]  # row-major 3 x 3: world = c^T f, written as its sums
                    w = [f0 * c[0] + f1 * c[3] + f2 * c[6], f0 * c[1] + f1 * c[4] + f2 * c[7],
                         f0 * c[2] + f1 * c[5] + f2 * c[8]]
                    # the contact force acts on geom[1] along +normal, on geom[0] opposite
                    if side == 0:
                        w = [-x for x in w]
                    if rot_t is not None:
                        w = (rot_t @ np.array(w)).tolist()
                    acc = out[k]
                    acc[0] += w[0]
                    acc[1] += w[1]
                    acc[2] += w[2]
        return np.array(out), touching

    def _normal_loads(self) -> np.ndarray:
        return self.tyre_forces_body()[:, 2]

    # --- helpers ------------------------------------------------------------------
    def _ackermann(self, delta: float, half: float | None = None) -> tuple[float, float]:
        """Left/right road-wheel angles whose axes meet on the rear-axle line (half: the
        track over twice the wheelbase)."""
        if abs(delta) < 1e-9:
            return 0.0, 0.0
        cot = 1.0 / math.tan(delta)
        if half is None:
            half = self.track_width_m / (2.0 * self.wheelbase_m)
        return math.atan(1.0 / (cot - half)), math.atan(1.0 / (cot + half))

    def _ackermann_inverse(self, left: float, right: float) -> float:
        tl, tr = math.tan(left), math.tan(right)
        if tl * tr <= 0.0 or abs(tl + tr) < 1e-12:
            return 0.5 * (left + right)  # near straight or servo transient: no common pole
        return math.atan(2.0 * tl * tr / (tl + tr))

    def _warning_count(self) -> np.ndarray:
        return np.array(self.data.warning.number)

    def _check(self, where: str) -> None:
        d = self.data
        # the common case in two sums: no new warning, every entry finite (a sum is
        # finite iff they all are, or it overflowed: then the full test below decides);
        # Python's sum of the lists: numpy's reduction costs ~3 us on arrays this small
        if sum(self._warning_numbers.tolist()) == self._warning_total and math.isfinite(
                sum(d.qpos.tolist()) + sum(d.qvel.tolist()) + sum(d.act.tolist())):
            return
        counts = self._warning_count()
        new = np.nonzero(counts > self._warnings)[0]
        if new.size:
            names = ", ".join(_warning_names().get(int(i), str(i)) for i in new)
            raise StateError(f"MuJoCo warning during {where} at t={d.time:.3f} s: {names}")
        for name in ("qpos", "qvel", "act"):
            if not np.isfinite(getattr(d, name)).all():
                raise StateError(f"non-finite MuJoCo {name} during {where} at t={d.time:.3f} s")
