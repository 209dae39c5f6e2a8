"""When a sweep run counts as a success (the `success` column of results.csv).

A run succeeds when all of these hold:
- the supervisor activated the NMPC (`activated_at_s` set);
- the car did not spin out (|beta| < 1 rad while moving, sim.loop.SPIN_SIDESLIP_RAD);
- the NMPC held the requested drift: RMS sideslip error over the scored hold
  windows (steady driver steering, first 2 s after each change skipped)
  <= SUCCESS_HOLD_SIDESLIP_RMS_RAD = 0.1 rad;
- authority went back to the driver (`deactivated_at_s` set), which the
  supervisor only does after |beta| <= 0.02 rad held for its dwell time,
  i.e. the car was recovered to straight driving;
- the run ended normally (`termination` completed): no controller abort, no plant
  stop, no interruption, no exception. QP failures are counted but do not fail a
  run by themselves: the loop handles them by applying the shifted previous plan,
  and if they hurt, the hold error shows it.

0.1 rad (5.7 deg) is a quarter of the 0.4 rad drift the scenarios ask for: a
run inside it holds a drift recognisably at the requested angle, one outside
it either fails to build the drift or oscillates around it.
"""

from __future__ import annotations

SUCCESS_HOLD_SIDESLIP_RMS_RAD = 0.1


def run_success(metrics: dict) -> tuple[bool, str]:
    """(success, reason of the first failed criterion or ''); read from the typed fields."""
    termination = metrics.get("termination")
    if termination in ("interrupted", "ended_by_driver", "controller_aborted",
                       "plant_stopped"):
        return False, termination.replace("_", " ")
    if metrics.get("activated_at_s") is None:
        return False, "not activated"
    if metrics.get("spun_out"):
        return False, "spun out"
    hold = metrics.get("hold_sideslip_rms_error_rad")
    if hold is None:
        return False, "no hold window scored"
    if not hold <= SUCCESS_HOLD_SIDESLIP_RMS_RAD:
        return False, f"hold beta RMS {hold:.3f} > {SUCCESS_HOLD_SIDESLIP_RMS_RAD} rad"
    if metrics.get("deactivated_at_s") is None:
        return False, "not deactivated"
    return True, ""
