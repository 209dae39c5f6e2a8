"""One Real-Time Iteration sample as CasADi Functions, built from controller.ocp.

Pieces (each a Function; the interpreted path calls them one by one):
- observe: the offset-free disturbance update from the one-sample prediction error (the
  first ND entries of the model parameters p; the axle frictions p[ND:] are set from
  outside, controller.friction);
- prepare: linearise Phi along the guess and build the Gauss-Newton QP in scaled step
  variables (d xi = D_x d xi~, d u = D_u d u~);
- the QP solver (HPIPM, stage-wise OCP structure), d xi_0 fixed by equal bounds;
- expand: add the step to the guess, u_0 clipped to its bounds;
- shift: move the plan one sample Ts forward on the (possibly non-uniform) grid.
`sample` chains them into one Function, which the compiled path turns into C.

The Gauss-Newton Hessian is derived from the residual h: its linear entries
(ocp.LINEAR_TERMS) give a constant part, built once (the build refuses a "linear"
entry whose Jacobian is not constant instead of silently freezing it); the others
(the front-slip soft limit) give a part evaluated at every stage of the guess.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from controller.model import NU, NX
from controller.ocp import LINEAR_TERMS, ND, NP, NREF, Ocp, terminal_residual

# Throttle in % and its rate in %/s are 2-3 orders larger than the angles; unscaled,
# the interior-point QP stalls at its tolerance even when it sits on the optimum.
STATE_SCALE = np.array([1.0, 0.1, 0.1, 1.0, 10.0])
INPUT_SCALE = np.array([1.0, 100.0])
# Keeps the QP Hessian positive definite: r, delta_c, tau_c carry no cost.
REGULARISATION = 1e-6
# cse: the Jacobians repeat the step's subexpressions (sin and cos of the same angles, the
# tyres' powers); merged, each value is computed once: the same bits from 11 % fewer
# instructions (benchmarks/bench_rti_stage.py: the stages about 6 % faster)
STAGE_OPTIONS = {"cse": True}


def _gauss_newton_hessian(h, z, weights) -> np.ndarray:
    jac = ca.jacobian(h, z)
    if ca.depends_on(jac, z):
        raise NotImplementedError("the residual is nonlinear: the Gauss-Newton Hessian "
                                  "would have to be evaluated per stage")
    jac = np.array(ca.DM(ca.evalf(jac)))
    return jac.T @ np.diag(weights) @ jac


class RtiFunctions:
    """The Functions of one RTI sample for one OCP (see module docstring)."""

    def __init__(self, ocp: Ocp, qp_options: dict, disturbance_mask: np.ndarray,
                 disturbance_filter_time_s: float, disturbance_limit: np.ndarray):
        self.ocp = ocp
        n = self.n = ocp.n
        self.nw = n * (NX + NU) + NX
        self.scale = np.concatenate([np.tile(np.concatenate([STATE_SCALE, INPUT_SCALE]), n),
                                     STATE_SCALE])
        self._build_stage()
        self._build_prepare()
        self._build_solver(qp_options)
        self._build_expand_and_shift()
        self._build_observe(disturbance_mask, disturbance_filter_time_s, disturbance_limit)
        self._build_sample()
        acc = ocp.step.mapaccum(n)
        x0, U, p = ca.MX.sym("x0", NX), ca.MX.sym("U", NU, n), ca.MX.sym("p", NP)
        self.rollout = ca.Function("rollout", [x0, U, p], [acc(
            x0, U, ca.repmat(p, 1, n), ca.DM(ocp.interval_s).T)])

    # ------------------------------------------------------------------ pieces
    def _build_stage(self) -> None:
        ocp = self.ocp
        x, u = ca.SX.sym("x", NX), ca.SX.sym("u", NU)
        p, dt, ref = ca.SX.sym("p", NP), ca.SX.sym("dt"), ca.SX.sym("ref", NREF)
        on = ca.SX.sym("yaw_rate_on")  # the stage's entry of ocp.yaw_rate_on
        xu = ca.vertcat(x, u)
        xn = ocp.step(x, u, p, dt)
        h = ocp.residual(x, u, ref, p, on)
        h_n = terminal_residual(x, ref)
        w, w_n = ocp.stage_weights, ocp.terminal_weights
        grad = dt * ca.mtimes(ca.jacobian(h, xu).T, ca.DM(w) * h)
        nonlinear = [i for i in range(h.numel()) if i not in LINEAR_TERMS]
        jac_nl = ca.jacobian(h[nonlinear], xu)
        # scaled like the QP variables: the stage block of D H D
        d_xu = ca.DM(np.concatenate([STATE_SCALE, INPUT_SCALE]))
        jac_nl = jac_nl @ ca.diag(d_xu)
        hess_nl = dt * ca.mtimes([jac_nl.T, ca.diag(ca.DM(w[nonlinear])), jac_nl])
        self._stage = ca.Function("rti_stage", [x, u, p, dt, ref, on],
                                  [xn, ca.jacobian(xn, x), ca.jacobian(xn, u), grad, hess_nl],
                                  STAGE_OPTIONS)
        self._terminal_gradient = ca.Function("rti_terminal", [x, ref], [
            ca.mtimes(ca.jacobian(h_n, x).T, ca.DM(w_n) * h_n)])
        stage_h = _gauss_newton_hessian(h[LINEAR_TERMS], xu, w[LINEAR_TERMS])
        terminal_h = _gauss_newton_hessian(h_n, x, w_n)
        blocks = [dt_k * stage_h for dt_k in ocp.interval_s] + [terminal_h]
        dense = np.zeros((self.nw, self.nw))
        o = 0
        for b in blocks:
            dense[o:o + len(b), o:o + len(b)] = b
            o += len(b)
        dense = dense * np.outer(self.scale, self.scale) + REGULARISATION * np.eye(self.nw)
        self.hessian = ca.sparsify(ca.DM(dense))  # the constant part
        self._stage_hessian_pattern = self._stage.sparsity_out(4)
        # the QP's Hessian pattern: the constant part and every stage's varying block
        varying = np.zeros((self.nw, self.nw), dtype=bool)
        rows, cols = self._stage_hessian_pattern.get_triplet()
        for k in range(self.n):
            o = k * (NX + NU)
            varying[np.array(rows, dtype=int) + o, np.array(cols, dtype=int) + o] = True
        both = (np.abs(dense) > 0) | varying
        self.hessian_sparsity = ca.Sparsity.triplet(self.nw, self.nw, *map(list, np.nonzero(both)))

    def _build_prepare(self) -> None:
        ocp, n = self.ocp, self.n
        X, U = ca.MX.sym("X", NX, n + 1), ca.MX.sym("U", NU, n)
        ref, p = ca.MX.sym("ref", NREF), ca.MX.sym("p", NP)
        xn, a_all, b_all, g_all, h_all = self._stage.map(n, "serial")(
            X[:, :n], U, ca.repmat(p, 1, n), ca.DM(ocp.interval_s).T, ca.repmat(ref, 1, n),
            ca.DM(ocp.yaw_rate_on).T)
        hess = self._hessian(h_all)
        self.a_sparsity, a = self._constraint_matrix(a_all, b_all)
        rhs = -ca.vec(ca.diag(ca.DM(1.0 / STATE_SCALE)) @ (xn - X[:, 1:]))
        scale = ca.DM(self.scale)
        g = ca.vertcat(ca.vec(g_all), self._terminal_gradient(X[:, n], ref)) * scale
        w_cur = ca.vertcat(ca.vec(ca.vertcat(X[:, :n], U)), X[:, n])
        w_lo, w_hi = ocp.bounds()
        self.cost = ca.Function("rti_cost", [X, U, ref, p], [ocp.objective(X, U, ref, p)])
        self.prepare = ca.Function(
            "rti_prepare", [X, U, ref, p],
            [a, *(ca.densify(v) for v in (rhs, g, (ca.DM(w_lo) - w_cur) / scale,
                                          (ca.DM(w_hi) - w_cur) / scale)),
             ocp.objective(X, U, ref, p), hess],
            ["X", "U", "ref", "p"], ["a", "rhs", "g", "lbx", "ubx", "cost", "h"])

    def _hessian(self, h_all):
        """The QP Hessian (scaled variables): the constant part plus each stage's block of
        the nonlinear residual entries (h_all: the mapped blocks side by side, so block k's
        nonzeros are contiguous, in the pattern's column-major order)."""
        const = ca.MX(ca.DM(self.hessian))
        pattern = self._stage_hessian_pattern
        if pattern.nnz() == 0:
            return ca.project(const, self.hessian_sparsity)
        rows, cols = pattern.get_triplet()
        nnz = pattern.nnz()
        entries = []  # (row, column, index into h_all's nonzeros)
        for k in range(self.n):
            o = k * (NX + NU)
            entries += [(r + o, c + o, k * nnz + e)
                        for e, (r, c) in enumerate(zip(rows, cols, strict=True))]
        entries.sort(key=lambda e: (e[1], e[0]))  # column-major: CasADi's nonzero order
        r_all, c_all, src = (list(v) for v in zip(*entries, strict=True))
        varying = ca.MX(ca.Sparsity.triplet(self.nw, self.nw, r_all, c_all), h_all.nz[:][src])
        return ca.project(const + varying, self.hessian_sparsity)

    def _constraint_matrix(self, a_all, b_all):
        """[A~_k B~_k -I] per stage (the HPIPM layout) as a sparse MX made of the nonzeros of
        the mapped Jacobians; A~ = D_x^-1 A D_x, B~ = D_x^-1 B D_u. The pattern is the
        Jacobians' structural one: a pattern probed numerically at one point once dropped
        d r+/d beta (zero there, about -1 near the drift) from every QP."""
        n = self.n
        sp_a, sp_b = self._stage.sparsity_out(1), self._stage.sparsity_out(2)
        nnz_a, nnz_b = sp_a.nnz(), sp_b.nnz()
        entries = []  # (row, column, index into the values below, scale factor)
        for k in range(n):
            c0 = k * (NX + NU)
            for e, (i, j) in enumerate(zip(*sp_a.get_triplet(), strict=True)):
                entries.append((k * NX + i, c0 + j, k * nnz_a + e,
                                STATE_SCALE[j] / STATE_SCALE[i]))
            for e, (i, j) in enumerate(zip(*sp_b.get_triplet(), strict=True)):
                entries.append((k * NX + i, c0 + NX + j, n * nnz_a + k * nnz_b + e,
                                INPUT_SCALE[j] / STATE_SCALE[i]))
            for i in range(NX):
                entries.append((k * NX + i, c0 + NX + NU + i, n * (nnz_a + nnz_b), 1.0))
        entries.sort(key=lambda e: (e[1], e[0]))  # column-major: CasADi's nonzero order
        rows, cols, src, factor = (list(c) for c in zip(*entries, strict=True))
        sparsity = ca.Sparsity.triplet(n * NX, self.nw, rows, cols)
        values = ca.vertcat(a_all.nz[:], b_all.nz[:], -1.0)
        return sparsity, ca.MX(sparsity, values[src] * ca.DM(factor))

    def _build_solver(self, qp_options: dict) -> None:
        # HPIPM on the sparse stage-wise QP: ~0.08 ms, 2 interior-point iterations (median).
        # Condensing (generated C) + DAQP took about as long, 0.084 ms, but was measured on a
        # simpler QP (the constant Hessian's diagonal), on which HPIPM needs 5 iterations
        # (benchmarks/bench_rti_qp_solvers.py, docs/performance.md round 7)
        n = self.n
        opts = {"N": n, "nx": [NX] * (n + 1), "nu": [NU] * n + [0], "ng": [0] * (n + 1),
                "error_on_fail": False, "hpipm": qp_options}
        self.solver = ca.conic("hpipm_qp", "hpipm",
                               {"h": self.hessian_sparsity, "a": self.a_sparsity}, opts)
        # the QP alone, for the compiled timing breakdown (`drift-testbed bench`)
        g, rhs = ca.MX.sym("g", self.nw), ca.MX.sym("rhs", n * NX)
        lbx, ubx = ca.MX.sym("lbx", self.nw), ca.MX.sym("ubx", self.nw)
        a = ca.MX.sym("a", self.a_sparsity)
        h = ca.MX.sym("h", self.hessian_sparsity)
        sol = self.solver(h=h, g=g, a=a, lba=rhs, uba=rhs, lbx=lbx, ubx=ubx)
        self.qp = ca.Function("rti_qp", [h, g, a, rhs, lbx, ubx],
                              [sol["x"], ca.vertcat(sol["lam_x"], sol["lam_a"])],
                              ["h", "g", "a", "rhs", "lbx", "ubx"], ["dw", "multipliers"])

    def _build_expand_and_shift(self) -> None:
        ocp, n = self.ocp, self.n
        X, U = ca.MX.sym("X", NX, n + 1), ca.MX.sym("U", NU, n)
        dw = ca.MX.sym("dw", self.nw)
        step = dw * ca.DM(self.scale)
        body = ca.reshape(step[:n * (NX + NU)], NX + NU, n)
        x_new = X + ca.horzcat(body[:NX, :], step[n * (NX + NU):])
        u_new = U + body[NX:, :]
        u0 = ca.fmin(ca.fmax(u_new[:, 0], ca.DM(ocp.input_lower)), ca.DM(ocp.input_upper))
        self.expand = ca.Function("rti_expand", [X, U, dw], [x_new, u_new, u0],
                                  ["X", "U", "dw"], ["X_new", "U_new", "u0"])
        p = ca.MX.sym("p", NP)
        states, inputs = shift_matrices(ocp.node_times_s, ocp.sample_time_s)
        x_end = ocp.step(X[:, n], U[:, n - 1], p, ocp.sample_time_s)
        self.shift = ca.Function(
            "rti_shift", [X, U, p],
            [ca.horzcat(ca.mtimes(X, ca.sparsify(ca.DM(states))), x_end),
             ca.mtimes(U, ca.sparsify(ca.DM(inputs)))],
            ["X", "U", "p"], ["X_shifted", "U_shifted"])

    def _build_observe(self, mask, filter_time_s: float, limit) -> None:
        x, x_prev = ca.MX.sym("x", NX), ca.MX.sym("x_prev", NX)
        u_prev, p, on = ca.MX.sym("u_prev", NU), ca.MX.sym("p", NP), ca.MX.sym("on")
        pred = self.ocp.step(x_prev, u_prev, p, self.ocp.sample_time_s)
        error = (x[:ND] - pred[:ND]) * ca.DM(mask)
        d = p[:ND]
        d_new = ca.fmin(ca.fmax(d + on * error / filter_time_s, ca.DM(-limit)), ca.DM(limit))
        self.observe = ca.Function("rti_observe", [x, x_prev, u_prev, p, on],
                                   [ca.vertcat(d_new, p[ND:])],
                                   ["x", "x_prev", "u_prev", "p", "on"], ["p_new"])

    def _build_sample(self) -> None:
        """observe -> prepare -> QP (d xi_0 = x - X_0) -> expand -> shift, one Function."""
        n = self.n
        x, X, U = ca.MX.sym("x", NX), ca.MX.sym("X", NX, n + 1), ca.MX.sym("U", NU, n)
        ref, p = ca.MX.sym("ref", NREF), ca.MX.sym("p", NP)
        x_prev, u_prev, on = ca.MX.sym("x_prev", NX), ca.MX.sym("u_prev", NU), ca.MX.sym("on")
        p_new = self.observe(x, x_prev, u_prev, p, on)
        a, rhs, g, lbx, ubx, cost, h = self.prepare(X, U, ref, p_new)
        lbx, ubx = fix_initial_step(lbx, ubx, x, X)
        sol = self.solver(h=h, g=g, a=a, lba=rhs, uba=rhs, lbx=lbx, ubx=ubx)
        x_new, u_new, u0 = self.expand(X, U, sol["x"])
        x_s, u_s = self.shift(x_new, u_new, p_new)
        # plan_sum: one number that is finite iff the whole new plan is (the caller's check);
        # lam_a is an output because the generated HPIPM call crashes when it is not requested
        plan_sum = ca.sum1(ca.vec(x_s)) + ca.sum1(ca.vec(u_s))
        self.sample = ca.Function(
            "rti_sample", [x, X, U, ref, p, x_prev, u_prev, on],
            [u0, x_s, u_s, p_new, cost, plan_sum, ca.vertcat(sol["lam_x"], sol["lam_a"])],
            ["x", "X", "U", "ref", "p", "x_prev", "u_prev", "on"],
            ["u0", "X_next", "U_next", "p_new", "cost", "plan_sum", "multipliers"])


def fix_initial_step(lbx, ubx, x, X):
    """Equal bounds d xi~_0 = (x - X_0) / D_x: the measured state enters the QP here."""
    dx0 = (x - X[:, 0]) / ca.DM(STATE_SCALE)
    return ca.vertcat(dx0, lbx[NX:]), ca.vertcat(dx0, ubx[NX:])


def interpolation_matrices(node_times_s: np.ndarray, query_s) -> tuple[np.ndarray, np.ndarray]:
    """S_x (N+1, Q) and S_u (N, Q) such that X @ S_x is X linearly interpolated at the query
    times and U @ S_u the input held at them (that of the interval containing the time)."""
    t = np.asarray(node_times_s, dtype=float)
    n = len(t) - 1
    tol = 1e-9 * float(np.min(np.diff(t)))
    s_x = np.zeros((n + 1, len(query_s)))
    s_u = np.zeros((n, len(query_s)))
    for k, tau in enumerate(query_s):
        j = min(int(np.searchsorted(t, tau + tol, side="right")) - 1, n - 1)
        frac = (tau - t[j]) / (t[j + 1] - t[j])
        frac = 0.0 if abs(frac) < 1e-9 else 1.0 if abs(frac - 1.0) < 1e-9 else frac
        s_x[j, k] += 1.0 - frac
        s_x[j + 1, k] += frac
        s_u[j, k] = 1.0
    return s_x, s_u


def shift_matrices(node_times_s: np.ndarray, shift_s: float) -> tuple[np.ndarray, np.ndarray]:
    """X_shifted[:, :N] = X @ S_x and U_shifted = U @ S_u: the plan at t_k + Ts. On a uniform
    grid both are exact shifts by one node."""
    return interpolation_matrices(node_times_s, np.asarray(node_times_s)[:-1] + shift_s)
