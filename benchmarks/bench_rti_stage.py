"""The RTI linearisation's stage function with and without CasADi's common-subexpression
elimination, compiled alike and timed interleaved in one process.

    python benchmarks/bench_rti_stage.py [--rounds 15]

The stage (controller.rti_sample: the ERK4 step, its Jacobians, the gradient and the
nonlinear Hessian block) is mapped over the shooting intervals as in `rti_prepare`, on
inputs near the paper's drift. Prints whether both give the same bits and the median
time of each; on a shared machine compare the ratio, not the times.
"""

from __future__ import annotations

import argparse
import json
import time

import casadi as ca
import numpy as np

from controller import rti_sample
from controller.compiled import CompiledLibrary
from controller.nmpc import NmpcSettings, RtiNmpc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15)
    args = ap.parse_args()
    variants = {}
    for name, options in (("without_cse", {}), ("with_cse", {"cse": True})):
        rti_sample.STAGE_OPTIONS = options  # read when the stage Function is built
        nmpc = RtiNmpc(NmpcSettings(jit=False))
        variants[name] = nmpc.functions._stage
    n = nmpc.n
    rng = np.random.default_rng(0)
    drift = np.tile([20.0, -0.4, 0.6, -1.5, 40.0], n) * (1 + 0.05 * rng.standard_normal(5 * n))
    inputs = [drift, rng.standard_normal(2 * n), np.tile(nmpc.parameters, n),
              np.full(n, 0.04), np.tile([20.0, -0.4], n), np.ones(n)]
    calls = {}
    for name, f in variants.items():
        mapped = f.map(n, "serial")
        sym = mapped.mx_in()
        mapped = ca.Function(f"bench_stage_{name}", sym, mapped.call(sym))
        call = CompiledLibrary([mapped], mapped.name()).functions[mapped.name()]
        for buf, value in zip(call.inputs.values(), inputs, strict=True):
            buf[:] = value
        call()
        calls[name] = call
    same = all(np.array_equal(a, b) for a, b in zip(
        calls["without_cse"].outputs.values(), calls["with_cse"].outputs.values(), strict=True))
    times = {name: [] for name in calls}
    for _ in range(args.rounds):
        for name, call in calls.items():
            t0 = time.perf_counter()
            for _ in range(1000):
                call()
            times[name].append((time.perf_counter() - t0) * 1e3 / 1000)
    ratio = np.median(np.divide(times["with_cse"], times["without_cse"]))
    print(json.dumps({"same_bits": same, "intervals": n,
                      "instructions": {k: v.n_instructions() for k, v in variants.items()},
                      "median_ms": {k: float(np.median(v)) for k, v in times.items()},
                      "ratio_with_to_without": float(ratio)}))


if __name__ == "__main__":
    main()
