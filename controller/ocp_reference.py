"""The NMPC's OCP (controller.ocp) solved to convergence with IPOPT.

Used as the reference in `drift-testbed bench` (speed-up of RTI over a
converged solve on the same states) and to tell RTI effects from OCP effects.
It is built from the same declaration as the RTI: grid, step, cost, bounds.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from controller.model import NU, NX
from controller.nmpc import RtiNmpc
from controller.ocp import NP, NREF


class IpoptOcp:
    def __init__(self, nmpc: RtiNmpc, max_iterations: int = 200, tolerance: float = 1e-8):
        self.nmpc = nmpc
        ocp = nmpc.ocp
        n = self.n = ocp.n
        w = ca.MX.sym("w", n * (NX + NU) + NX)  # [x0, u0, ..., xN] as in the QP
        p = ca.MX.sym("p", NX + NREF + NP)  # measured state, reference, model parameters
        body = ca.reshape(w[: n * (NX + NU)], NX + NU, n)
        X = ca.horzcat(body[:NX, :], w[n * (NX + NU):])
        U = body[NX:, :]
        model_p = p[NX + NREF:]
        gaps = ocp.step.map(n)(X[:, :n], U, ca.repmat(model_p, 1, n), ca.DM(ocp.interval_s).T)
        g = ca.vertcat(X[:, 0] - p[:NX], ca.vec(gaps - X[:, 1:]))
        cost = ocp.objective(X, U, p[NX:NX + NREF], model_p)
        self._solver = ca.nlpsol("ipopt_ocp", "ipopt", {"x": w, "f": cost, "g": g, "p": p}, {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": max_iterations, "ipopt.tol": tolerance,
        })
        self._ng = NX * (n + 1)
        self._bounds = ocp.bounds()

    def solve(self, state, reference, guess_X=None, guess_U=None):
        """Returns (u0, X (5, N+1), U (2, N), solve_ms, success); guesses in the same shapes
        (default: the NMPC's current plan, on its shooting grid)."""
        n = self.n
        if guess_X is None:
            guess_X, guess_U = self.nmpc.plan_states.T, self.nmpc.plan_inputs.T
        w0 = np.concatenate([np.vstack([guess_X[:, :n], guess_U]).T.ravel(), guess_X[:, n]])
        p = np.concatenate([np.asarray(state, float), np.asarray(reference, float),
                            self.nmpc.parameters])
        t0 = time.perf_counter()
        sol = self._solver(x0=w0, p=p, lbx=self._bounds[0], ubx=self._bounds[1],
                           lbg=np.zeros(self._ng), ubg=np.zeros(self._ng))
        ms = 1e3 * (time.perf_counter() - t0)
        ok = bool(self._solver.stats()["success"])
        wopt = np.asarray(sol["x"]).ravel()
        body = wopt[:-NX].reshape(n, NX + NU)
        X = np.vstack([body[:, :NX], wopt[-NX:]]).T
        U = body[:, NX:].T
        return U[:, 0].copy(), X, U, ms, ok
