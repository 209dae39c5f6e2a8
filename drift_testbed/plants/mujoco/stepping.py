"""The MuJoCo plant's steps between two controller samples as one compiled C call.

MujocoPlant.step(n) does, every 1 ms plant step: the steering command through the
optional delay and the rate limit into the two servos (Ackermann), the motor map on
the motor speed of the last forward pass, the aerodynamic drag, the calibrated
tyre's friction damping (tyre.py), mj_step, the tyre-contact count and (with sensor
latency) a copy of the state for the delayed sensor. In Python that is ~13 us per
step around the ~11 us of mj_step itself. Here the same operations, in the same
order and with the same floating-point operations, run in C, calling MuJoCo's own
mj_step through the libmujoco the Python bindings loaded (the model and data
pointers are the bindings' own, so Python sees every change).

MujocoPlant._step_python is the reference and the fallback (no C compiler): the
two give the same trajectory bit for bit (tests/test_mujoco_stepping.py), so a
run's files do not depend on which one ran. Three details keep them identical:
- the motor map is CasADi's C code for the plant's MotorParams expression (one
  source), the function the Python path evaluates through Function.buffer();
- the drag uses math.hypot, which CPython rounds correctly (C's hypot is off by an
  ulp on ~0.4 % of inputs): `cr_hypot` below is a correctly rounded hypot in
  double-double arithmetic (no FMA: the build has no -march, so x86-64's baseline
  has none and the compiler cannot contract a*b+c);
- the tyre damping uses numpy's hypot, which is C's.
"""

from __future__ import annotations

import ctypes
import glob
import os

import casadi as ca
import numpy as np

from controller.compiled import CompiledLibrary
from drift_testbed.plants.mujoco.lazy import mujoco

# st[] (doubles, read and written by both paths): the plant's actuator state
ST_STEER_CMD, ST_STEER_RL, ST_THROTTLE, ST_TORQUE, ST_DELAY_HEAD = range(5)
# constants (doubles) after the state
(ST_MAX_RATE_STEP, ST_HALF_TRACK_RATIO, ST_TORQUE_SCALE, ST_DRAG_K, ST_INV_MAX_SLIP,
 ST_MIN_SPEED) = range(5, 11)
N_ST = 11
# iv[] (ints)
(IV_STEER_L, IV_STEER_R, IV_MOTOR, IV_HUB, IV_SPIN, IV_CONTACT, IV_PAIR0, IV_DELAY,
 IV_TYRE, IV_DRAG, IV_SNAPSHOT, IV_CHASSIS) = range(12)
N_IV = 12
# ptr[] (double arrays)
(P_QPOS, P_QVEL, P_CTRL, P_XFRC, P_ACTVEL, P_SENSOR, P_SOLREF, P_TOUCHED, P_DELAY, P_SNAP,
 P_TYRE_K, P_RADIUS) = range(12)
N_PTR = 12
SNAPSHOT = 10  # per step with latency: qpos[3:7] (orientation), qvel[0:6]

# CPython's math.atan2 in C, for the C that must give what a Python formula gives
PY_ATAN2 = r"""
#include <math.h>

/* CPython's math.atan2 (its special cases of NaN, infinities and zeros, else C's) */
static double drift_py_atan2(double y, double x) {
  const double pi = 3.14159265358979323846;
  if (isnan(x) || isnan(y)) return NAN;
  if (isinf(y)) {
    if (isinf(x)) return copysign(copysign(1.0, x) == 1.0 ? pi * 0.25 : pi * 0.75, y);
    return copysign(pi / 2, y);
  }
  if (isinf(x) || y == 0.0) {
    if (copysign(1.0, x) == 1.0) return copysign(0.0, y);
    return copysign(pi, y);
  }
  return atan2(y, x);
}
"""

SOURCE = PY_ATAN2 + r"""

typedef void (*drift_mj_step_fn)(const void*, void*);

/* a * b = p + e exactly (Dekker / Veltkamp, no FMA) */
static void drift_two_prod(double a, double b, double* p, double* e) {
  const double split = 134217729.0; /* 2^27 + 1 */
  double t, ah, al, bh, bl;
  *p = a * b;
  t = split * a; ah = t - (t - a); al = a - ah;
  t = split * b; bh = t - (t - b); bl = b - bh;
  *e = ((ah * bh - *p) + ah * bl + al * bh) + al * bl;
}

/* sqrt(x^2 + y^2) rounded to nearest (CPython's math.hypot), for finite moderate x, y */
static double drift_cr_hypot(double x, double y) {
  double p1, e1, p2, e2, sh, sl, t, h, q, f, r, delta, ulp;
  drift_two_prod(x, x, &p1, &e1);
  drift_two_prod(y, y, &p2, &e2);
  sh = p1 + p2; t = sh - p1; sl = (p1 - (sh - t)) + (p2 - t) + e1 + e2;
  h = sqrt(sh);
  if (!(h > 0.0) || !isfinite(h)) return hypot(x, y);
  drift_two_prod(h, h, &q, &f);
  r = ((sh - q) - f) + sl;       /* x^2 + y^2 - h^2 */
  delta = r / (2.0 * h);         /* sqrt(x^2 + y^2) - h, to first order */
  ulp = nextafter(h, INFINITY) - h;
  if (delta > 0.5 * ulp) return nextafter(h, INFINITY);
  ulp = h - nextafter(h, 0.0);
  if (delta < -0.5 * ulp) return nextafter(h, 0.0);
  return h;
}

CASADI_SYMBOL_EXPORT double drift_test_hypot(double x, double y) { return drift_cr_hypot(x, y); }

static void drift_ackermann(double delta, double half, double* left, double* right) {
  double cot;
  if (fabs(delta) < 1e-9) { *left = 0.0; *right = 0.0; return; }
  cot = 1.0 / tan(delta);
  *left = atan(1.0 / (cot - half));
  *right = atan(1.0 / (cot + half));
}

CASADI_SYMBOL_EXPORT int drift_mujoco_steps(drift_mj_step_fn step, const void* m, void* d,
                                            double** ptr, const int* iv, double* st, int n) {
  double *qpos = ptr[0], *qvel = ptr[1], *ctrl = ptr[2], *xfrc = ptr[3], *act_vel = ptr[4];
  double *sensor = ptr[5], *solref = ptr[6], *touched = ptr[7], *delay = ptr[8];
  double *snap = ptr[9], *tyre_k = ptr[10], *radius = ptr[11];
  double w[8];
  casadi_int iw[1];
  int k, i;
  for (k = 0; k < n; ++k) {
    double target = st[0], change, in0, in1, out;
    const casadi_real* arg[2];
    casadi_real* res[1];
    if (iv[7] > 0) {  /* delay ring: the oldest command out, this one in */
      int head = (int)st[4];
      double oldest = delay[head];
      delay[head] = target;
      st[4] = (double)((head + 1) % iv[7]);
      target = oldest;
    }
    /* Python's min(max(v, -s), s) */
    change = (target - st[1] < -st[5]) ? -st[5] : ((target - st[1] > st[5]) ? st[5]
                                                   : target - st[1]);
    st[1] += change;
    if (change != 0.0) {
      double left, right;
      drift_ackermann(st[1], st[6], &left, &right);
      ctrl[iv[0]] = left;
      ctrl[iv[1]] = right;
    }
    in0 = st[2]; in1 = act_vel[iv[2]];
    arg[0] = &in0; arg[1] = &in1; res[0] = &out;
    motor_torque(arg, res, iw, w, 0);
    st[3] = out * st[7];
    ctrl[iv[2]] = st[3];
    if (iv[9]) {
      double vx = qvel[0], vy = qvel[1];
      double kd = -st[8] * drift_cr_hypot(vx, vy);
      xfrc[0] = kd * vx;
      xfrc[1] = kd * vy;
    }
    if (iv[8]) {
      for (i = 0; i < 4; ++i) {
        double vxw = sensor[iv[3] + 3 * i], vyw = sensor[iv[3] + 3 * i + 1];
        double slip = sensor[iv[4] + i] * radius[i];
        double ref;
        slip = slip - vxw;
        slip = hypot(slip, vyw);
        slip = slip * st[9];
        ref = fabs(vxw);
        ref = (ref >= st[10] || isnan(ref)) ? ref : st[10];
        ref = (ref >= slip || isnan(ref)) ? ref : slip;
        solref[2 * (iv[6] + i) + 1] = -(tyre_k[i] / ref);
      }
    }
    step(m, d);
    for (i = 0; i < 4; ++i) touched[i] = touched[i] + sensor[iv[5] + i];
    if (iv[10]) {
      double* row = snap + 10 * k;
      for (i = 0; i < 4; ++i) row[i] = qpos[3 + i];
      for (i = 0; i < 6; ++i) row[4 + i] = qvel[i];
    }
  }
  return 0;
}

typedef void (*drift_quat2mat_fn)(double*, const double*);

/* MujocoPlant._truth_rows of k snapshot rows: [V, beta, r] per row, with the same
   operations in the same order (MuJoCo's own mju_quat2Mat, rot^T v as its sums left to
   right, omega x c, CPython's hypot and atan2) */
CASADI_SYMBOL_EXPORT int drift_truth_rows(drift_quat2mat_fn quat2mat, const double* snap,
                                          int k, const double* c, double* out) {
  double rot[9];
  int j;
  for (j = 0; j < k; ++j) {
    const double* row = snap + 10 * j;
    const double *v = row + 4, *w = row + 7;
    double vx, vy;
    quat2mat(rot, row);
    vx = rot[0] * v[0] + rot[3] * v[1] + rot[6] * v[2];
    vy = rot[1] * v[0] + rot[4] * v[1] + rot[7] * v[2];
    vx = vx + (w[1] * c[2] - w[2] * c[1]);
    vy = vy + (w[2] * c[0] - w[0] * c[2]);
    out[3 * j] = drift_cr_hypot(vx, vy);
    out[3 * j + 1] = drift_py_atan2(vy, vx);
    out[3 * j + 2] = w[2];
  }
  return 0;
}
"""


def _libmujoco() -> ctypes.CDLL:
    """The libmujoco the bindings loaded (the same file, so the same loaded library)."""
    folder = os.path.dirname(mujoco.__file__)
    found = sorted(glob.glob(os.path.join(folder, "libmujoco.so*")) +
                   glob.glob(os.path.join(folder, "libmujoco*.dylib")))
    if not found:
        raise OSError(f"no libmujoco next to the mujoco bindings in {folder}")
    return ctypes.CDLL(found[0])


class CompiledSteps:
    """drift_mujoco_steps bound to one plant's MuJoCo model and data."""

    def __init__(self, torque_fn: ca.Function, model, data, ptrs: list[np.ndarray],
                 iv: np.ndarray, st: np.ndarray):
        self.library = CompiledLibrary([torque_fn], "mujoco_steps", extra_source=SOURCE,
                                       extra_flags=["-fexceptions"])
        lib = self.library._lib
        self._fn = lib.drift_mujoco_steps
        self._fn.restype = ctypes.c_int
        self._fn.argtypes = [ctypes.c_void_p] * 6 + [ctypes.c_int]
        self._keep = (model, data, ptrs, iv, st)  # the pointers below point into these
        self._step = ctypes.cast(_libmujoco().mj_step, ctypes.c_void_p).value
        self._ptr = (ctypes.c_void_p * N_PTR)(*(a.ctypes.data for a in ptrs))
        self._args = (self._step, model._address, data._address, ctypes.addressof(self._ptr),
                      iv.ctypes.data, st.ctypes.data)

    def __call__(self, n: int) -> None:
        self._fn(*self._args, n)

    def truth_rows(self, snapshots: np.ndarray, cog_local: np.ndarray, out: np.ndarray):
        """A function of k: MujocoPlant._truth_rows(snapshots[:k]) in C, into out[:k] (the
        arrays: C-contiguous float64, snapshots (rows, SNAPSHOT), out (rows, 3))."""
        fn = self.library._lib.drift_truth_rows
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_void_p] * 2 + [ctypes.c_int] + [ctypes.c_void_p] * 2
        quat2mat = ctypes.cast(_libmujoco().mju_quat2Mat, ctypes.c_void_p).value
        keep = (snapshots, cog_local, out)  # the pointers point into these
        snap_p, cog_p, out_p = (a.ctypes.data for a in keep)

        def rows(k: int) -> np.ndarray:
            fn(quat2mat, snap_p, k, cog_p, out_p)
            return keep[2][:k]
        return rows
