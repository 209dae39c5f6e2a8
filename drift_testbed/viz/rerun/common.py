"""Names, colours and rates shared by the Rerun modules, and the lazy rerun import."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from controller.errors import ConfigError

APP_ID = "drift-testbed"
TIMELINE = "sim_time"
CORNERS = ("fl", "fr", "rl", "rr")
# trail colours by mode: on the dark ground of the 3D views, and on the white phase plane
MODE_COLORS_3D = {"driver": (225, 225, 225), "active": (255, 125, 40),
                  "handover": (250, 215, 50)}
MODE_COLORS_2D = {"driver": (70, 130, 230), "active": (230, 80, 30), "handover": (200, 160, 0)}
MODE_COLORS = MODE_COLORS_2D
GROUND_HALF_M = 500.0  # drawn extent of an unbounded MuJoCo plane (paper-drift spans ~250 m)
TRAIL_Z_M = 0.03  # just above the ground so the trail is not hidden by it
VELOCITY_ARROW_S = 0.25  # the velocity arrow is V x 0.25 s long (5 m at 20 m/s)
BODY_AXIS_M = 4.0  # heading arrow: longer than half the car, so its tip clears the nose
ARROW_LIFT_M = 0.15  # the state arrows start this far above the roof: drawn over the body
WHEEL_TOP_LIFT_M = 0.05  # tyre footprints drawn this far above the roof (seen from above)
DEFAULT_SCENE_EVERY = 4  # 25 Hz 3D scene at the 100 Hz controller rate
DEFAULT_FLUSH_EVERY = 100  # 1 s of samples per send_columns batch (a live viewer lags that much)
# to a file only (no viewer waits): 5 s per batch. Every send_columns call costs ~0.6 ms
# whatever its size, and there are ~45 entities per batch
FILE_FLUSH_EVERY = 500
TRAIL_CHUNK_S = 5.0
SPAWN_PORT = 9876  # the viewer's default gRPC port
# widths in UI points (negative radii in Rerun): visible at any zoom of any view
TRAIL_RADIUS = -1.5
PLAN_RADIUS = -2.0

# Cameras that follow the car (Pinhole + Transform3D, see observer.py). The 3D views track
# them (a view tracks a camera entity exactly; a Transform3D-only entity is not followed).
CHASE_CAMERA = "world/cameras/chase"
EVENT_LIST = "event_list"  # the events as one markdown document (wraps long lines)
VERDICT = "verdict"  # the task's verdict as a markdown table, logged once at the end
TOP_CAMERA = "world/cameras/top"
CHASE_BACK_M = 10.5  # behind the CoG, along the velocity
CHASE_UP_M = 5.5
CHASE_LOOK_AHEAD_M = 5.0  # looks at the ground this far ahead of the CoG (the plan runs there)
CHASE_FOV_Y_RAD = 0.9
TOP_UP_M = 60.0  # above the CoG, looking straight down, north (+y) up
TOP_FOV_Y_RAD = 0.55  # +/-17 m (vertically) around the car at that height

MEASURED = (30, 30, 30)
REFERENCE = (230, 80, 30)
DRIVER = (70, 130, 230)
APPLIED = (230, 80, 30)
THRESHOLD = (120, 90, 200)


@dataclasses.dataclass(frozen=True)
class Series:
    """One per-sample time series: an entity per line, so every line can be found, hidden
    and restyled by name in the viewer.

    key: the timeseries.csv column; transform: applied to the column before logging
    (None: logged as is); sparse: logged only at the samples where the value is finite
    and non-zero (failure flags: nothing is drawn while nothing fails)."""

    path: str
    key: str
    name: str
    color: tuple[int, int, int]
    transform: Callable[[np.ndarray], np.ndarray] | None = None
    sparse: bool = False

    def values(self, column: np.ndarray) -> np.ndarray:
        column = np.asarray(column, dtype=float)
        return column if self.transform is None else self.transform(column)


def _log10_positive(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(x > 0, np.log10(np.where(x > 0, x, 1.0)), np.nan)


SERIES = [
    Series("timeseries/speed/V", "speed_mps", "V [m/s]", MEASURED),
    Series("timeseries/speed/V_ref", "speed_ref_mps", "V_ref [m/s]", REFERENCE),
    Series("timeseries/sideslip/beta", "sideslip_rad", "beta [rad]", MEASURED),
    Series("timeseries/sideslip/beta_ref", "sideslip_ref_rad", "beta_ref [rad]", REFERENCE),
    Series("timeseries/yaw_rate/r", "yaw_rate_radps", "r [rad/s]", MEASURED),
    Series("timeseries/yaw_rate/r_eq", "yaw_rate_eq_radps", "r_eq (drift equilibrium) [rad/s]",
           REFERENCE),
    Series("timeseries/yaw_rate/r_activation", "yaw_rate_activation_radps",
           "lambda r_ss,max (activation) [rad/s]", THRESHOLD),
    Series("timeseries/steering_wheel/driver", "driver_steer_rad", "driver [rad]", DRIVER),
    Series("timeseries/steering_wheel/applied", "applied_steer_rad", "applied [rad]", APPLIED),
    Series("timeseries/throttle/driver", "driver_throttle_pct", "driver [%]", DRIVER),
    Series("timeseries/throttle/applied", "applied_throttle_pct", "applied [%]", APPLIED),
    Series("timeseries/road_wheel_angle/delta", "road_wheel_angle_rad", "delta [rad]", MEASURED),
    Series("timeseries/mode/code", "mode", "mode (0 driver, 1 active, 2 handover)", MEASURED),
    Series("timeseries/nmpc_time/solve_ms", "solve_time_ms", "solve [ms]", MEASURED),
    Series("timeseries/nmpc_time/preparation_ms", "preparation_ms", "preparation [ms]", DRIVER),
    Series("timeseries/nmpc_time/feedback_ms", "feedback_ms", "feedback [ms]", APPLIED),
    Series("timeseries/nmpc_qp/iterations", "qp_iterations", "QP iterations", MEASURED),
    # 1 at each failed QP only: no marks at all while every QP succeeds
    Series("timeseries/nmpc_qp/failed", "qp_failed", "QP failed", (220, 30, 30), sparse=True),
    # the cost spans decades (a spike at activation): its log keeps the hold readable
    Series("timeseries/nmpc_cost/log10_cost", "cost", "log10(NMPC cost)", MEASURED,
           transform=_log10_positive),
]
SERIES_KEYS = [s.key for s in SERIES]
CORNER_COLORS = [(70, 130, 230), (40, 170, 90), (230, 80, 30), (150, 60, 190)]
# (entity group, WheelData field, unit): sampled with the 3D scene
SLIP_SERIES = [
    ("timeseries/wheel_slip_ratio", "slip_ratio", "-"),
    ("timeseries/wheel_slip_angle", "slip_angle_rad", "rad"),
    ("timeseries/wheel_load", "normal_load_n", "N"),
]


def import_rerun():
    # imported here, not at the top: rerun costs 1-3 s to import on the shared 2-core
    # machine (measured), which a run that records nothing never pays
    try:
        import rerun
    except ImportError as exc:
        raise ConfigError(
            f"Rerun logging needs rerun-sdk (pip install 'rerun-sdk[catalog]>=0.41'): {exc}"
        ) from None
    return rerun


def rerun_available() -> bool:
    """Whether rerun-sdk can be imported (this module itself imports it only when used)."""
    try:
        import_rerun()
    except ConfigError:
        return False
    return True


def xyzw(wxyz) -> np.ndarray:
    """MuJoCo quaternions are (w, x, y, z); Rerun wants (x, y, z, w)."""
    q = np.asarray(wxyz, dtype=float)
    return q[..., [1, 2, 3, 0]]


def to_float(value) -> float:
    if value is None or value == "":
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan
