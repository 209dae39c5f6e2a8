"""The paper's own controller as settings: its structure, without this project's additions.

`PAPER_SETTINGS` maps a scenario section to the field values that turn the defaults
(the configuration that transfers across plants, docs/design-choices.md) back into the
controller of Sec. III: no disturbance observer, no friction adaptation, no soft limits
beyond the paper's cost, the paper's throttle-rate weight, static axle loads and flat
Fiala tyre (eq. (2); on the single-track plant, whose car is the controller's model, the
plant's tyre and loads too),
beta_ref stepping with delta_d, the hand-back from a straight line only, and the steering-rate bound
and weight the paper-structure tuning used (4 pi rad/s, numerator 150; the deviations
from the paper's printed numbers that the nominal-convergence experiment needs are kept,
see NmpcSettings). The registered controller "paper" (drift_testbed.controllers.paper)
applies them; a scenario's own tables still override them.
"""

from __future__ import annotations

import math

PAPER_SETTINGS: dict[str, dict[str, object]] = {
    "nmpc": {
        "disturbance_observer": False,
        "disturbance_filter_time_s": 0.3,
        "max_steer_rate_radps": 4 * math.pi,
        "weight_steer_rate": 150.0,
        "weight_front_slip": 0.0,
        "weight_sideslip_rate": 0.0,
        "weight_throttle_rate": 1e3,
        "weight_throttle_variation": 0.0,
        "weight_yaw_rate": 0.0,
    },
    "vehicle": {"sliding_friction_ratio": 1.0, "cog_height_m": 0.0},
    "supervisor": {"sideslip_ref_rate_radps": 0.0, "deactivation_grip_sideslip_rad": 0.0},
    "estimator": {"friction_adaptation": False},
}
