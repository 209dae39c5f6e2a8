"""MujocoPlant.wheel_data() as one compiled C call (the state archive asks for it every
4th sample: ~120 us in Python, of which MuJoCo's own calls are ~30 us).

The C does what MujocoPlant._wheel_data_python does, in its order and with its
floating-point operations: the same fields of the state copied into the plant's
scratch MjData, MuJoCo's mj_forward, mj_objectVelocity and mj_contactForce (through
the pointers of the libmujoco the bindings loaded, as the compiled steps call mj_step),
the road-plane heading, slips and forces as the Python's scalar formulas (C's sqrt is
IEEE's, CPython's atan2 written out: stepping.PY_ATAN2), and the contact forces summed
per tyre in the contacts' order. It reads mjData's fields through MuJoCo's own headers,
shipped with the bindings: without them (or a compiler) the Python runs, with the same
numbers bit for bit (tests/test_fast_paths_wheels.py).
"""

from __future__ import annotations

import ctypes
import os

import numpy as np

from controller.compiled import CompiledLibrary
from drift_testbed.plants.mujoco.lazy import mujoco
from drift_testbed.plants.mujoco.stepping import PY_ATAN2, _libmujoco

# rows of the output (4 wheels each): WheelData's numeric fields, then in_contact (0/1)
(ROW_KAPPA, ROW_ALPHA, ROW_LOAD, ROW_FX, ROW_FY, ROW_TOUCHING) = range(6)
N_ROWS = 6

SOURCE = PY_ATAN2 + r"""
#include <string.h>
#include <mujoco/mujoco.h>

typedef void (*drift_forward_fn)(const mjModel*, mjData*);
typedef void (*drift_objvel_fn)(const mjModel*, const mjData*, int, int, mjtNum*, int);
typedef void (*drift_cforce_fn)(const mjModel*, const mjData*, int, mjtNum*);

/* hub[4]: the hub sites; spin[4]: the wheels' spin dofs; tyre_of[ngeom]: the wheel of a
   tyre geom, else -1; radius[4]; out[6 * 4] (see ROW_*) */
CASADI_SYMBOL_EXPORT int drift_wheel_data(drift_forward_fn forward, drift_objvel_fn objvel,
                                          drift_cforce_fn cforce, const mjModel* m,
                                          const mjData* src, mjData* d, const int* hub,
                                          const int* spin, const int* tyre_of,
                                          const double* radius, double* out) {
  double hx[4], hy[4], world[4][3], vel[6], f6[6];
  int k, i, side;
  memcpy(d->qpos, src->qpos, sizeof(mjtNum) * m->nq);
  memcpy(d->qvel, src->qvel, sizeof(mjtNum) * m->nv);
  memcpy(d->act, src->act, sizeof(mjtNum) * m->na);
  memcpy(d->ctrl, src->ctrl, sizeof(mjtNum) * m->nu);
  memcpy(d->qacc_warmstart, src->qacc_warmstart, sizeof(mjtNum) * m->nv);
  memcpy(d->xfrc_applied, src->xfrc_applied, sizeof(mjtNum) * 6 * m->nbody);
  d->time = src->time;
  forward(m, d);
  for (k = 0; k < 4; ++k) {
    const mjtNum* xm = d->site_xmat + 9 * hub[k];
    double ax = xm[0], ay = xm[3], norm, vx, vy, ref;
    norm = sqrt(ax * ax + ay * ay);
    hx[k] = ax / norm;
    hy[k] = ay / norm;
    objvel(m, d, mjOBJ_SITE, hub[k], vel, 0);
    vx = vel[3] * hx[k] + vel[4] * hy[k];
    vy = -vel[3] * hy[k] + vel[4] * hx[k];
    ref = fabs(vx);
    ref = (0.5 > ref) ? 0.5 : ref; /* Python's max(ref, 0.5) */
    out[4 * 0 + k] = (d->qvel[spin[k]] * radius[k] - vx) / ref;
    out[4 * 1 + k] = -drift_py_atan2(vy, fabs(vx));
    world[k][0] = world[k][1] = world[k][2] = 0.0;
    out[4 * 5 + k] = 0.0;
  }
  for (i = 0; i < d->ncon; ++i) {
    const mjContact* con = d->contact + i;
    for (side = 0; side < 2; ++side) {
      const mjtNum* c = con->frame;
      double w0, w1, w2, f0, f1, f2;
      k = tyre_of[con->geom[side]];
      if (k < 0) continue;
      out[4 * 5 + k] = 1.0;
      cforce(m, d, i, f6);
      f0 = f6[0]; f1 = f6[1]; f2 = f6[2];
      w0 = f0 * c[0] + f1 * c[3] + f2 * c[6];
      w1 = f0 * c[1] + f1 * c[4] + f2 * c[7];
      w2 = f0 * c[2] + f1 * c[5] + f2 * c[8];
      if (side == 0) { w0 = -w0; w1 = -w1; w2 = -w2; }
      world[k][0] += w0;
      world[k][1] += w1;
      world[k][2] += w2;
    }
  }
  for (k = 0; k < 4; ++k) {
    out[4 * 2 + k] = world[k][2];
    out[4 * 3 + k] = hx[k] * world[k][0] + hy[k] * world[k][1];
    out[4 * 4 + k] = -hy[k] * world[k][0] + hx[k] * world[k][1];
  }
  return 0;
}
"""


def _include_dir() -> str:
    """MuJoCo's headers as the bindings ship them (for their plugins)."""
    folder = os.path.join(os.path.dirname(mujoco.__file__), "include")
    if not os.path.isfile(os.path.join(folder, "mujoco", "mujoco.h")):
        raise OSError(f"no MuJoCo headers next to the bindings in {folder}")
    return folder


class CompiledWheelData:
    """drift_wheel_data bound to one plant's model, data and scratch data: a call
    returns the (6, 4) rows (ROW_*) in a fresh array."""

    def __init__(self, model, data, scratch, hub_sites, spin_dofs, tyre_of_geom: dict,
                 radius):
        self.library = CompiledLibrary([], "mujoco_wheels", extra_source=SOURCE,
                                       extra_flags=[f"-I{_include_dir()}"])
        fn = self.library._lib.drift_wheel_data
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_void_p] * 11
        self._fn = fn
        lib = _libmujoco()
        pointers = [ctypes.cast(getattr(lib, name), ctypes.c_void_p).value
                    for name in ("mj_forward", "mj_objectVelocity", "mj_contactForce")]
        tyre_of = np.full(model.ngeom, -1, dtype=np.intc)
        for geom, k in tyre_of_geom.items():
            tyre_of[geom] = k
        arrays = (np.array(hub_sites, dtype=np.intc), np.array(spin_dofs, dtype=np.intc),
                  tyre_of, np.array(radius, dtype=float))
        self._keep = (model, data, scratch, arrays)  # the pointers below point into these
        self._head = (*pointers, model._address, data._address, scratch._address,
                      *(a.ctypes.data for a in arrays))

    def __call__(self) -> np.ndarray:
        out = np.empty((N_ROWS, 4))
        self._fn(*self._head, out.ctypes.data)
        return out
