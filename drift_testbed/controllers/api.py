"""The controller seam: what the closed loop (drift_testbed.sim.loop) asks of a controller.

Once per controller sample the loop passes the measurement [V, beta, r] and the
driver's input; the controller answers with the actuator commands to hold for
the sample and what it wants logged. The paper's supervisor + NMPC
(controllers/assisted.py), the driver alone (controllers/passthrough.py) and the
NMPC on fixed references (controllers/fixed_reference.py) implement it; a
package can register more under the entry-point group `drift_testbed.controllers`
(controllers/registry.py).
"""

from __future__ import annotations

import abc
import dataclasses
import math

import numpy as np

from controller.supervisor import Mode
from drift_testbed.events import Event

# The log's "mode" column: the recorder keeps floats, so a controller with the
# supervisor's modes logs each Mode as its code; the measures (tasks.metrics), the
# figures and the Rerun replay read it back with mode_of_code.
MODE_CODES: dict[Mode, float] = {Mode.DRIVER: 0.0, Mode.ACTIVE: 1.0, Mode.HANDOVER: 2.0}
_MODE_OF_CODE = {code: mode for mode, code in MODE_CODES.items()}


def mode_of_code(code: float) -> Mode:
    """The Mode a logged code stands for; NaN (no mode logged) is the driver's."""
    return _MODE_OF_CODE.get(code, Mode.DRIVER) if math.isfinite(code) else Mode.DRIVER


@dataclasses.dataclass(frozen=True)
class DriverInput:
    """The driver's wheel and pedal at a controller sample.

    | field | unit | meaning |
    | --- | --- | --- |
    | steer_wheel_rad | rad | steering-wheel angle delta_d at the sample instant (left +) |
    | throttle_pct | % | pedal tau_d in [0, 100] at the sample instant |
    | held_steer_wheel_rad | rad | what an actuator holding the driver's wheel gives over a sample |
    | held_throttle_pct | % | the same for the pedal (both: mid-sample for a scripted driver) |
    """

    steer_wheel_rad: float
    throttle_pct: float
    held_steer_wheel_rad: float
    held_throttle_pct: float


@dataclasses.dataclass
class ControlOutput:
    """What a controller does in one sample.

    | field | unit | meaning |
    | --- | --- | --- |
    | steer_wheel_rad, throttle_pct | rad, % | applied wheel and throttle at the sample (logged) |
    | road_wheel_angle_cmd_rad | rad | road-wheel command the plant holds over the sample |
    | throttle_cmd_pct | % | throttle command the plant holds over the sample |
    | mode | - | the controller's mode name; "driver" when the driver has full authority |
    | active | - | whether the controller has any authority |
    | speed_ref_mps, sideslip_ref_rad | m/s, rad | references being tracked (NaN if none) |
    | solve_time_ms | ms | optimisation time this sample (NaN if none ran) |
    | log | - | the controller's own columns (names in Controller.log_columns) |
    | plan | - | predicted states (nodes, 5) [V, beta, r, delta_c, tau_c], or None |
    | plan_times_s | s | time of each plan node from now, or None |
    | events | - | what happened this sample (activation, QP failure, ...) |
    | abort | - | a reason if the controller cannot go on (the run then ends) |
    """

    steer_wheel_rad: float
    throttle_pct: float
    road_wheel_angle_cmd_rad: float
    throttle_cmd_pct: float
    mode: str = "driver"
    active: bool = False
    speed_ref_mps: float = math.nan
    sideslip_ref_rad: float = math.nan
    solve_time_ms: float = math.nan
    log: dict = dataclasses.field(default_factory=dict)
    plan: np.ndarray | None = None
    plan_times_s: np.ndarray | None = None
    events: list[Event] = dataclasses.field(default_factory=list)
    abort: str | None = None


class Controller(abc.ABC):
    """A discrete-time controller sampled every `sample_time_s`."""

    sample_time_s: float
    #: names of the extra timeseries columns this controller fills in ControlOutput.log
    log_columns: tuple[str, ...] = ()

    def reset(self, time_s: float, measurement: np.ndarray) -> None:  # noqa: B027 - optional
        """Called once before the first step (the plant is already reset)."""

    @abc.abstractmethod
    def step(self, time_s: float, measurement: np.ndarray,
             driver: DriverInput | None) -> ControlOutput:
        """One sample: measurement = [V, beta, r] as measured; driver None if there is none."""
