"""HPIPM on the stage-wise QP against dense solvers on the condensed QP, same QPs.

    python benchmarks/bench_rti_qp_solvers.py [--modes] [shooting_intervals]

The QPs are those of the `drift-testbed bench` closed loop (single-track plant,
straight start at 15 m/s towards V = 20 m/s, beta = -0.43 rad) at the shipped
settings (or another number of shooting intervals). Each is solved by
- HPIPM (CasADi conic, OCP structure), as the RTI does;
- condensing (states eliminated, numpy; its cost is not counted) followed by
  DAQP and by qpOASES, which CasADi hot-starts from its previous active set.
Times are CasADi's own timers of each call (no Python overhead); the
step d u_0 is compared with HPIPM's. Then the compiled versions, called through
ctypes like the RTI sample: HPIPM (the library's rti_qp) against a CasADi
condensing Function followed by DAQP, both generated as C; this time the
condensing is counted.
--modes instead compares HPIPM's modes and tolerances on the same QPs: time,
iterations and |u_0 - u_0 of a converged solve (robust, 1e-10)|.
The solvers compared get the QP with the constant part of the Gauss-Newton Hessian (the
per-stage block of the front-slip soft limit, which the RTI adds, is left out), and the
condensing keeps only that Hessian's diagonal, so the dense solvers' u_0 differs from
HPIPM's by a few hundredths (max_du0_*). That QP takes HPIPM more interior-point
iterations than the RTI's own (median 5 against 2 on the shipped settings), so the
compiled comparison also times HPIPM on the RTI's QP (hpipm_compiled_rti_qp); a dense
solver would have to be measured on that QP, with the whole Hessian condensed, before it
could replace HPIPM.
"""

from __future__ import annotations

import json
import os
import sys
import time

import casadi as ca
import numpy as np

from controller.compiled import CompiledLibrary
from controller.model import NU, NX
from controller.nmpc import NmpcSettings, RtiNmpc
from controller.vehicle import VehicleParams
from drift_testbed.controllers.integrator import CommandIntegrator
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.single_track import SingleTrackPlant


def capture(settings: NmpcSettings, duration_s: float = 6.0) -> tuple[RtiNmpc, list]:
    """The QPs (and d xi_0) of a closed loop, taken on the interpreted path."""
    vp = VehicleParams()
    nmpc = RtiNmpc(settings, vp)
    plant = SingleTrackPlant(vehicle=vp)
    plant.reset(PlanarState(speed_mps=15.0))
    cmds = CommandIntegrator(settings, 0.0, 0.0)
    nmpc.reset(np.concatenate([plant.measure(), cmds.value]), (20.0, -0.43))
    qps = []
    for _ in range(int(round(duration_s / settings.sample_time_s))):
        x = np.concatenate([plant.measure(), cmds.value])
        nmpc.observe(x)
        nmpc.prepare()
        qp = dict(nmpc._qp)
        qp["lbx"], qp["ubx"] = qp["lbx"].copy(), qp["ubx"].copy()
        qp["lbx"][:NX] = qp["ubx"][:NX] = (x - nmpc.plan_states[0]) / np.array(
            [1.0, 0.1, 0.1, 1.0, 10.0])
        qps.append(qp)
        u, _ = nmpc.feedback(x)
        nmpc.shift()
        nmpc._remember(x, u)
        for _ in range(10):
            cmds.integrate(u, plant.timestep_s)
            plant.apply(vp.steering_ratio * cmds.steer_wheel_rad, cmds.throttle_pct)
            plant.step()
    return nmpc, qps


def condense(qp: dict, hessian: np.ndarray, n: int):
    """Dense QP in the inputs: min 1/2 u'Hu + g'u, lba <= A u <= uba, lbu <= u <= ubu."""
    a = np.array(ca.DM(qp["a"]).full())
    rhs = np.array(qp["rhs"]).ravel()
    g = np.array(qp["g"]).ravel()
    lbx, ubx = qp["lbx"], qp["ubx"]
    st = NX + NU
    ix = [np.arange(k * st, k * st + NX) for k in range(n + 1)]
    iu = [np.arange(k * st + NX, k * st + st) for k in range(n)]
    gam = np.zeros(((n + 1) * NX, n * NU))
    phi = np.zeros((n + 1) * NX)
    phi[:NX] = lbx[:NX]
    for k in range(n):
        rows = slice(k * NX, (k + 1) * NX)
        ak, bk = a[rows][:, ix[k]], a[rows][:, iu[k]]
        nxt, cur = slice((k + 1) * NX, (k + 2) * NX), slice(k * NX, (k + 1) * NX)
        gam[nxt] = ak @ gam[cur]
        gam[nxt, k * NU:(k + 1) * NU] = bk
        phi[nxt] = ak @ phi[cur] - rhs[rows]
    xs = np.concatenate(ix)
    us = np.concatenate(iu)
    q, r = hessian[xs], hessian[us]
    h = gam.T @ (q[:, None] * gam) + np.diag(r)
    grad = gam.T @ (q * phi + g[xs]) + g[us]
    finite = np.isfinite(lbx[xs]) | np.isfinite(ubx[xs])
    finite[:NX] = False  # x0 is fixed
    lba, uba = lbx[xs][finite] - phi[finite], ubx[xs][finite] - phi[finite]
    return h, grad, gam[finite], lba, uba, lbx[us], ubx[us]


def condensing_function(f, n: int, lbx_finite: np.ndarray) -> ca.Function:
    """The condensing of `condense` as one MX Function of the prepared QP (compiled with
    DAQP in the comparison); same variable order and data as the HPIPM QP."""
    a = ca.MX.sym("a", f.a_sparsity)
    rhs, g = ca.MX.sym("rhs", n * NX), ca.MX.sym("g", f.nw)
    lbx, ubx = ca.MX.sym("lbx", f.nw), ca.MX.sym("ubx", f.nw)
    hess = np.array(f.hessian.full()).diagonal()
    st = NX + NU
    gam = ca.MX(NX, n * NU)
    phi = lbx[:NX]
    h = ca.diag(ca.DM(np.concatenate([hess[k * st + NX:(k + 1) * st] for k in range(n)])))
    grad = ca.vertcat(*[g[k * st + NX:(k + 1) * st] for k in range(n)])
    rows, lo, hi = [], [], []
    for k in range(n):
        r = slice(k * NX, (k + 1) * NX)
        ak, bk = a[r, k * st:k * st + NX], a[r, k * st + NX:(k + 1) * st]
        e = ca.MX(NU, n * NU)
        e[:, k * NU:(k + 1) * NU] = ca.MX.eye(NU)
        gam = ca.mtimes(ak, gam) + ca.mtimes(bk, e)
        phi = ca.mtimes(ak, phi) - rhs[r]
        o = (k + 1) * st
        q = ca.DM(hess[o:o + NX])
        h += ca.mtimes(gam.T, ca.mtimes(ca.diag(q), gam))
        grad += ca.mtimes(gam.T, q * phi + g[o:o + NX])
        keep = np.flatnonzero(lbx_finite[o:o + NX])
        rows.append(gam[keep, :])
        lo.append(lbx[o + keep] - phi[keep])
        hi.append(ubx[o + keep] - phi[keep])
    iu = np.concatenate([np.arange(k * st + NX, (k + 1) * st) for k in range(n)])
    return ca.Function("condense", [a, rhs, g, lbx, ubx],
                       [ca.densify(h), ca.densify(grad), ca.densify(ca.vertcat(*rows)),
                        ca.vertcat(*lo), ca.vertcat(*hi), lbx[iu], ubx[iu]],
                       ["a", "rhs", "g", "lbx", "ubx"],
                       ["h", "g_d", "a_d", "lba", "uba", "lbu", "ubu"])


def compiled_comparison(nmpc: RtiNmpc, qps: list) -> dict:
    f, n = nmpc.functions, nmpc.n
    lo, _ = nmpc.ocp.bounds()
    # expanded to SX: scalar code without the MX sparse-product overhead (1.3x faster here)
    cond = condensing_function(f, n, np.isfinite(lo)).expand()
    nh, na = cond.size1_out(0), cond.size1_out(2)
    daqp = ca.conic("daqp_qp", "daqp", {"h": ca.Sparsity.dense(nh, nh),
                                        "a": ca.Sparsity.dense(na, nh)}, {})
    sym = {k: ca.MX.sym(k, cond.sparsity_out(i)) for i, k in enumerate(cond.name_out())}
    sol = daqp(h=sym["h"], g=sym["g_d"], a=sym["a_d"], lba=sym["lba"], uba=sym["uba"],
               lbx=sym["lbu"], ubx=sym["ubu"])
    dense = ca.Function("dense_qp", list(sym.values()), [sol["x"]], list(sym), ["du"])
    lib = CompiledLibrary([cond, dense], "rti_condensed_daqp")
    c, d = lib.functions["condense"], lib.functions["dense_qp"]
    hp = nmpc.library.functions["rti_qp"] if nmpc.library else None
    constant_h = np.asarray(ca.project(f.hessian, f.hessian_sparsity).nonzeros())
    t = {"hpipm_compiled": [], "condensing_compiled": [], "daqp_compiled": [],
         "hpipm_compiled_rti_qp": []}
    iterations = {"hpipm_compiled": [], "hpipm_compiled_rti_qp": []}
    err = []
    for qp in qps:
        data = {"a": np.asarray(ca.DM(qp["a"]).nonzeros()), "rhs": np.array(qp["rhs"]).ravel(),
                "g": np.array(qp["g"]).ravel(), "lbx": qp["lbx"], "ubx": qp["ubx"]}
        for k, v in data.items():
            c.inputs[k][:] = v
            if hp:
                hp.inputs[k][:] = v
        t0 = time.perf_counter()
        c()
        t1 = time.perf_counter()
        for k in d.inputs:
            d.inputs[k][:] = c.outputs[k]
        t2 = time.perf_counter()
        d()
        t3 = time.perf_counter()
        t["condensing_compiled"].append(1e3 * (t1 - t0))
        t["daqp_compiled"].append(1e3 * (t3 - t2))
        if hp:
            # the RTI's own QP (its Hessian with the per-stage block), then the QP the
            # dense solvers were given (the constant Hessian): its solve is compared
            hp.inputs["h"][:] = np.asarray(ca.project(ca.DM(qp["h"]), f.hessian_sparsity)
                                           .nonzeros())
            for name, h in (("hpipm_compiled_rti_qp", None), ("hpipm_compiled", constant_h)):
                if h is not None:
                    hp.inputs["h"][:] = h
                t4 = time.perf_counter()
                hp()
                t[name].append(1e3 * (time.perf_counter() - t4))
                iterations[name].append(hp.qp_iterations)
            err.append(float(np.abs(d.outputs["du"][:NU] - hp.outputs["dw"][NX:NX + NU]).max()))
    out = {k: {"median_ms": float(np.median(v)), "p99_ms": float(np.percentile(v, 99))}
           | ({"median_iterations": float(np.median(iterations[k]))} if k in iterations else {})
           for k, v in t.items() if v}
    out["max_du0_daqp_vs_hpipm"] = max(err) if err else None
    return out


def hpipm_modes(nmpc: RtiNmpc, qps: list) -> None:
    from controller.nmpc import qp_options

    f, n = nmpc.functions, nmpc.n
    unscale = np.array([1.0, 100.0])  # INPUT_SCALE: u_0 in rad/s and %/s

    def solver(mode, tol, iters):
        s = NmpcSettings(shooting_intervals=n, qp_mode=mode, qp_tolerance=tol,
                         qp_max_iterations=iters)
        return ca.conic("q", "hpipm", {"h": f.hessian.sparsity(), "a": f.a_sparsity},
                        {"N": n, "nx": [NX] * (n + 1), "nu": [NU] * n + [0],
                         "ng": [0] * (n + 1), "error_on_fail": False, "hpipm": qp_options(s)})

    def solve(s, qp):
        sol = s(h=f.hessian, g=qp["g"], a=qp["a"], lba=qp["rhs"], uba=qp["rhs"],
                lbx=qp["lbx"], ubx=qp["ubx"])
        return np.array(sol["x"]).ravel()[NX:NX + NU] * unscale, s.stats()

    tight = solver("robust", 1e-10, 300)
    refs = [solve(tight, qp)[0] for qp in qps]
    for mode, tol in [("robust", 1e-6), ("balance", 1e-6), ("speed", 1e-6), ("speed", 1e-4),
                      ("speed", 1e-3), ("speed_abs", 1e-6), ("speed_abs", 1e-4)]:
        s = solver(mode, tol, 50)
        t, it, err, fails = [], [], [], 0
        for qp, ref in zip(qps, refs, strict=True):
            u, st = solve(s, qp)
            t.append(solver_ms(st))
            it.append(st["iter_count"])
            fails += not st["success"]
            err.append(np.abs(u - ref))
        err = np.array(err)
        print(json.dumps({"mode": mode, "tolerance": tol, "median_ms": float(np.median(t)),
                          "p99_ms": float(np.percentile(t, 99)),
                          "iterations_median": float(np.median(it)), "iterations_max": max(it),
                          "failures": fails, "max_u0_error": err.max(axis=0).tolist()}))


def solver_ms(stats: dict) -> float:
    return 1e3 * sum(stats[f"t_wall_{p}"] for p in ("preprocessing", "solver", "postprocessing"))


def main(n_intervals: int | None) -> None:
    settings = NmpcSettings() if n_intervals is None else NmpcSettings(
        shooting_intervals=n_intervals)
    nmpc, qps = capture(settings)
    f, n = nmpc.functions, nmpc.n
    hess = np.array(f.hessian.full()).diagonal()
    dense = [condense(qp, hess, n) for qp in qps]
    h0, _, a0, *_ = dense[0]
    solvers = {
        "daqp": ca.conic("daqp", "daqp", {"h": ca.Sparsity.dense(*h0.shape),
                                          "a": ca.Sparsity.dense(*a0.shape)}, {}),
        "qpoases": ca.conic("qpoases", "qpoases", {"h": ca.Sparsity.dense(*h0.shape),
                                                   "a": ca.Sparsity.dense(*a0.shape)},
                            {"printLevel": "none", "error_on_fail": False}),
    }
    t = {"hpipm": []} | {k: [] for k in solvers}
    du0 = {k: [] for k in solvers}
    for qp, (h, grad, ad, lba, uba, lbu, ubu) in zip(qps, dense, strict=True):
        sol = f.solver(h=f.hessian, g=qp["g"], a=qp["a"], lba=qp["rhs"], uba=qp["rhs"],
                       lbx=qp["lbx"], ubx=qp["ubx"])
        t["hpipm"].append(solver_ms(f.solver.stats()))
        ref = np.array(sol["x"]).ravel()[NX:NX + NU]
        for name, s in solvers.items():
            out = s(h=h, g=grad, a=ad, lba=lba, uba=uba, lbx=lbu, ubx=ubu)
            t[name].append(solver_ms(s.stats()))
            du0[name].append(float(np.abs(np.array(out["x"]).ravel()[:NU] - ref).max()))
    print(json.dumps({"load_average": os.getloadavg(), "shooting_intervals": n,
                      "condensed_size": [int(h0.shape[0]), int(a0.shape[0])],
                      "qps": len(qps)}))
    for name, v in t.items():
        print(json.dumps({"solver": name, "median_ms": float(np.median(v)),
                          "p99_ms": float(np.percentile(v, 99)), "max_ms": float(np.max(v)),
                          "max_du0_vs_hpipm": max(du0[name]) if name in du0 else 0.0}))
    print(json.dumps(compiled_comparison(nmpc, qps)))


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--modes"]
    n_arg = int(args[0]) if args else None
    if "--modes" in sys.argv:
        _nmpc, _qps = capture(NmpcSettings() if n_arg is None
                              else NmpcSettings(shooting_intervals=n_arg))
        print(json.dumps({"load_average": os.getloadavg(), "shooting_intervals": _nmpc.n}))
        hpipm_modes(_nmpc, _qps)
    else:
        main(n_arg)
