"""A damped Newton iteration for the drift equilibria's small square systems.

The equilibrium solver's exact solve (controller.equilibrium) and the phase portrait's
equilibria (controller.phase_plane) used scipy.optimize.root (MINPACK's hybrid Powell
method). Importing scipy.optimize costs ~0.5 CPU s of every process that searches for an
equilibrium, which is every drift run (the activation logs the equilibrium's yaw rate)
and every phase-plane figure: a sixth of a short run, paid again by every sweep worker.
From the starts those callers give (the screen's near-roots, a nearby equilibrium, the
portrait's grid of seeds) a Newton step with a backtracking line search reaches the same
roots: on 184 screen end points (V 8-30 m/s, beta -0.7..0.5 rad) the same roots found
and missed, within 3e-13 (tests/test_newton.py); on 378 phase portraits the same
isolated equilibria (the portrait drops non-isolated ones, controller.phase_plane).
"""

from __future__ import annotations

import numpy as np

# a step is halved while it does not reduce the residual, at most this many times (down
# to 1/4096 of Newton's: a search that has to creep further has lost its way)
_BACKTRACKS = 12


def newton_root(fun, z0, tol: float, max_iterations: int = 50) -> np.ndarray | None:
    """A z with max|residual(z)| <= tol, from z0; None if none is reached.

    fun(z) -> (residual, Jacobian) as numpy arrays (n,) and (n, n). Each iteration takes
    the Newton step (least squares where the Jacobian is singular) and halves it until
    the residual's 2-norm falls; a step that cannot reduce it, or a non-finite number,
    ends the search without a root.
    """
    z = np.array(z0, dtype=float)
    res, jac = fun(z)
    for _ in range(max_iterations + 1):
        if not np.all(np.isfinite(res)):
            return None
        if np.max(np.abs(res)) <= tol:
            return _polished(fun, z, res, jac)
        try:
            step = np.linalg.solve(jac, res)
        except np.linalg.LinAlgError:
            step = np.linalg.lstsq(jac, res, rcond=None)[0]
        if not np.all(np.isfinite(step)):
            return None
        norm = _norm(res)
        for _ in range(_BACKTRACKS):
            z_new = z - step
            res_new, jac_new = fun(z_new)
            if _norm(res_new) < norm:
                break
            step = 0.5 * step
        else:
            return None
        z, res, jac = z_new, res_new, jac_new
    return None


def _polished(fun, z, res, jac) -> np.ndarray:
    """z after one more Newton step if that step reduces the residual: from within the
    tolerance convergence is quadratic, so the root is then exact to rounding (as
    MINPACK's, which stops on its step size) instead of to the tolerance's ~1e-7."""
    try:
        z_new = z - np.linalg.solve(jac, res)
    except np.linalg.LinAlgError:
        return z
    res_new, _ = fun(z_new)
    return z_new if _norm(res_new) <= _norm(res) else z


def _norm(res: np.ndarray) -> float:
    """The residual's 2-norm; inf where it is not finite or overflows (a step that far
    out is simply not taken)."""
    if not np.all(np.isfinite(res)):
        return np.inf
    with np.errstate(over="ignore"):
        return float(np.linalg.norm(res))
