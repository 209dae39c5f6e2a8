"""Tasks: what a run is for and when it succeeds (drift_testbed.tasks.api).

Built-in tasks (registered in pyproject.toml, group `drift_testbed.tasks`, like plants
and controllers): `drift` (drift_testbed.tasks.drift), `quiet` (tasks.quiet) and
`convergence` (tasks.convergence).
"""

from drift_testbed.tasks.api import (
    SPIN_MIN_SPEED_MPS,
    SPIN_SIDESLIP_RAD,
    Criterion,
    Task,
    TaskSpec,
    Verdict,
    verdict_of,
)
from drift_testbed.tasks.convergence import ConvergenceTask, ConvergenceThresholds
from drift_testbed.tasks.drift import DriftTask, DriftThresholds
from drift_testbed.tasks.quiet import QuietTask, QuietThresholds

DRIFT = TaskSpec("drift", 1, DriftThresholds, DriftTask, ("drift",),
                 "the requested drift held, steady, built without a wild swing, handed back")
QUIET = TaskSpec("quiet", 1, QuietThresholds, QuietTask, ("drift",),
                 "no drift asked for: the controller never takes authority, nothing spins")
CONVERGENCE = TaskSpec("convergence", 1, ConvergenceThresholds, ConvergenceTask,
                       ("convergence",),
                       "NMPC on from t = 0: every initial state reaches the drift equilibrium")

__all__ = ["CONVERGENCE", "DRIFT", "QUIET", "SPIN_MIN_SPEED_MPS", "SPIN_SIDESLIP_RAD",
           "ConvergenceTask", "ConvergenceThresholds", "Criterion", "DriftTask",
           "DriftThresholds", "QuietTask", "QuietThresholds", "Task", "TaskSpec", "Verdict",
           "verdict_of"]
