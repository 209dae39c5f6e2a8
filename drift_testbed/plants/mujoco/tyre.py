"""The calibrated MuJoCo contact tyre: friction damping scheduled with speed; tyre contacts.

MuJoCo's friction constraint drives a contact's slip velocity to zero at the rate
B = b / dmax (direct-form pair solreffriction "-0 -b"). In steady cornering that
gives an axle a slip angle alpha = a_y / (B V) plus a regulariser term
proportional to the force, i.e. a cornering stiffness that grows in proportion to
speed V for a fixed b. Writing, before each step,

    b_i = K_axle / max(|v_x,i|, v_min, |v_slip,i| / s_max)

into `model.pair_solreffriction[i, 1]` makes it constant: C_axle = c K_axle, with
c set by the contact's inertia and regulariser, so K is calibrated once per axle
against Table I (drift_testbed/characterise/calibrate_mujoco.py, run as
`python -m drift_testbed.characterise.calibrate_mujoco`). v_min (2 m/s) keeps b finite at
rest; the s_max term only acts on a saturated tyre (slip above 0.3, the peak is at
~0.07) and bounds the separating acceleration of a fast-spinning wheel, which
otherwise leaves the road on most steps. K, v_min and s_max live in the MJCF
(<custom> numerics of car.xml).

v_x, v_y and the wheel spin come from the hub velocimeters and spin-rate sensors, which
MuJoCo evaluates at the start of the previous step (1 ms old); the speed changes by
< 0.1 % in that time.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controller.errors import ConfigError
from drift_testbed.plants.mujoco.lazy import mujoco

CORNER_AXLES = (("fl", "front"), ("fr", "front"), ("rl", "rear"), ("rr", "rear"))
NUMERICS = ("tyre_k_front", "tyre_k_rear", "tyre_min_speed", "tyre_max_slip")


def _numeric(model: mujoco.MjModel, name: str) -> float:
    try:
        return float(model.numeric(name).data[0])
    except KeyError:
        raise ConfigError(f"the MJCF car has no <custom><numeric name={name!r}>, which the "
                          "calibrated tyre (tyre = 'calibrated') needs") from None


def _sensor_adr(model: mujoco.MjModel, name: str) -> int:
    try:
        return int(model.sensor_adr[model.sensor(name).id])
    except KeyError:
        raise ConfigError(f"model has no sensor {name!r} (docs/plants/mujoco.md, "
                          "'Structure and naming')") from None


@dataclasses.dataclass(frozen=True)
class TyreConstants:
    """The calibrated tyre's constants as written in the MJCF (car.xml <custom>)."""

    k_front: float  # m/s^2
    k_rear: float  # m/s^2
    min_speed_mps: float
    max_slip: float

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> TyreConstants:
        return cls(*(_numeric(model, n) for n in NUMERICS))


def _contiguous(model: mujoco.MjModel, names: list[str], width: int) -> int:
    """sensordata address of sensors `names`, which must follow one another (so that a
    plain slice, not a fancy index, reads them: this runs every plant step)."""
    adr = [_sensor_adr(model, n) for n in names]
    if adr != list(range(adr[0], adr[0] + width * len(adr), width)):
        raise ConfigError(f"sensors {', '.join(names)} must be declared one after another")
    return adr[0]


class TyreSchedule:
    """Writes b = K / max(|v_x|, v_min, |v_slip| / s_max) into the four tyre pairs.

    Everything is a view on MuJoCo's arrays and every operation writes into a
    preallocated buffer: ~10 small ufunc calls per plant step.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData,
                 rolling_radius_m: np.ndarray) -> None:
        self.constants = c = TyreConstants.from_model(model)
        wheels = [w for w, _ in CORNER_AXLES]
        self.k = np.array([c.k_front if axle == "front" else c.k_rear
                           for _, axle in CORNER_AXLES])
        pairs = [model.pair(f"{w}_road").id for w in wheels]
        if pairs != list(range(pairs[0], pairs[0] + 4)):
            raise ConfigError("the tyre pairs fl_road ... rr_road must be declared in this order")
        self.pair0 = pairs[0]
        self._b = model.pair_solreffriction[pairs[0]:pairs[0] + 4, 1]
        model.pair_solreffriction[pairs[0]:pairs[0] + 4, 0] = -0.0
        sd = data.sensordata
        hub = _contiguous(model, [f"{w}_hub_velocity" for w in wheels], 3)
        spin = _contiguous(model, [f"{w}_spin_rate" for w in wheels], 1)
        self.hub_adr, self.spin_adr = hub, spin  # for the compiled steps (stepping.py)
        hub_v = sd[hub:hub + 12].reshape(4, 3)
        self._vx, self._vy = hub_v[:, 0], hub_v[:, 1]
        self._spin = sd[spin:spin + 4]  # same instant as the hub velocities
        self._radius = np.asarray(rolling_radius_m, dtype=float)
        self._inv_max_slip = 1.0 / c.max_slip
        self._min_speed = c.min_speed_mps
        self._slip, self._ref = np.zeros(4), np.zeros(4)

    def damping(self) -> np.ndarray:
        """b per tyre (1/s) for the current sensor readings."""
        slip, ref = self._slip, self._ref
        np.multiply(self._spin, self._radius, out=slip)
        np.subtract(slip, self._vx, out=slip)
        np.hypot(slip, self._vy, out=slip)
        np.multiply(slip, self._inv_max_slip, out=slip)
        np.abs(self._vx, out=ref)
        np.maximum(ref, self._min_speed, out=ref)
        np.maximum(ref, slip, out=ref)
        return np.divide(self.k, ref, out=ref)

    def update(self) -> None:
        np.negative(self.damping(), out=self._b)


class ContactCounter:
    """Plant steps on which each tyre touched the road (the MJCF's <c>_tyre_contact sensors:
    MuJoCo counts each tyre's contacts among those the step used; a sphere on a plane has
    at most one)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        adr = self.sensor_adr = _contiguous(model, [f"{w}_tyre_contact" for w, _ in
                                                    CORNER_AXLES], 1)
        self._found = data.sensordata[adr:adr + 4]
        self.touched = np.zeros(4)
        self.steps = 0

    def reset(self) -> None:
        self.steps = 0
        self.touched[:] = 0.0

    def count(self) -> None:
        np.add(self.touched, self._found, out=self.touched)
        self.steps += 1

    def coverage(self) -> dict[str, float]:
        if self.steps == 0:
            return {w: 1.0 for w, _ in CORNER_AXLES}
        return {w: float(t / self.steps)
                for (w, _), t in zip(CORNER_AXLES, self.touched, strict=True)}
