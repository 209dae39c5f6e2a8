"""Fiala lateral tyre model (paper eq. 2) and the rear friction circle (eq. 3).

Written once with CasADi operations so it works on floats, numpy arrays and
CasADi symbols alike.
"""

from __future__ import annotations

import casadi as ca


def saturation_slip_tangent(cornering_stiffness_npr, max_force_n):
    """tan(alpha_s) = 3 F_y,max / C_alpha: where the Fiala polynomial reaches F_y,max."""
    return 3.0 * max_force_n / cornering_stiffness_npr


def fiala_lateral_force(tan_alpha, cornering_stiffness_npr, max_force_n,
                        sliding_ratio=1.0, sliding_width=1.0):
    """Lateral axle force F_y(alpha) of eq. (2), optionally falling beyond the peak.

    The two branches are joined by clipping tan(alpha) to +/- tan(alpha_s)
    instead of branching: the polynomial has zero slope at tan(alpha_s), so the
    clipped form is the exact Fiala model and is C^1 everywhere, which is what
    the Gauss-Newton linearisation needs (no if_else with a derivative jump).

    sliding_ratio < 1 (not in the paper; 1 = eq. (2) exactly): beyond alpha_s the force
    falls from F_y,max towards sliding_ratio * F_y,max, as a real tyre's sliding friction
    is below its peak, by the factor 1 - (1 - ratio) (1 - exp(-(e / width)^2)) with e the
    excess of |tan(alpha)| over tan(alpha_s); the factor has zero slope at e = 0, so the
    force stays C^1.
    """
    c = cornering_stiffness_npr
    fmax = max_force_n
    zs = saturation_slip_tangent(c, fmax)
    z = ca.fmax(-zs, ca.fmin(zs, tan_alpha))
    force = c * z - c**2 / (3.0 * fmax) * ca.fabs(z) * z + c**3 / (27.0 * fmax**2) * z**3
    # with sliding_ratio = 1 the factor is exactly 1 (CasADi folds it away: eq. (2)'s graph)
    excess = ca.fmax(0.0, ca.fabs(tan_alpha) - zs)
    return force * (1.0 - (1.0 - sliding_ratio) * (1.0 - ca.exp(-(excess / sliding_width) ** 2)))


# The friction circle sqrt((mu Fz)^2 - Fx^2) has no real value once the motor
# asks for more than mu Fz, and an infinite slope at the limit. We pass the
# demanded force through a smooth saturation at RESERVE * mu Fz (a p-norm
# clip, p = 12: below 60 % of the limit it changes Fx by < 1e-4 relative), so
# the lateral capacity never drops below sqrt(1 - 0.99^2) = 14 % of mu Fz.
FRICTION_RESERVE = 0.99
_SAT_POWER = 12


def saturate_longitudinal_force(fx_n, mu_fz_n):
    """Smoothly limit a demanded longitudinal force to FRICTION_RESERVE * mu Fz."""
    limit = FRICTION_RESERVE * mu_fz_n
    return fx_n / (1.0 + (fx_n / limit) ** _SAT_POWER) ** (1.0 / _SAT_POWER)


def friction_circle_lateral_capacity(fx_n, mu_fz_n):
    """F_y,max = sqrt((mu Fz)^2 - Fx^2) for an already saturated Fx (eq. 3)."""
    return ca.sqrt(mu_fz_n**2 - fx_n**2)
