"""`drift-testbed bench [--json]`: NMPC, plant and closed-loop speed on this machine."""

from __future__ import annotations

import json
import os

from controller.errors import ConfigError
from controller.nmpc import NmpcSettings
from drift_testbed.bench.closed_loop import DEFAULT_PLANTS, bench_closed_loop, plant_alone_factor
from drift_testbed.bench.nmpc import bench_nmpc
from drift_testbed.commands.args import number
from drift_testbed.config import apply_overrides, build
from drift_testbed.plants import plant_names
from drift_testbed.progress import Progress

# what each closed-loop entry means (drift_testbed/bench/closed_loop.py has the details)
CLOSED_LOOP_ROWS = (
    ("closed_loop_s", "closed loop (CPU time, less the timers)"),
    ("physics_s", "  physics"),
    ("plant_python_s", "  plant Python"),
    ("nmpc_compiled_s", "  NMPC compiled call"),
    ("controller_python_s", "  controller Python"),
    ("archive_wheel_data_s", "  wheel data for the state archive"),
    ("loop_glue_s", "  loop glue"),
    ("outputs_s", "outputs (csv, json, npz; after the run)"),
    ("figures_s", "figures (3 PNGs; after the run)"),
)
# every part is CPU time of the benchmark's process (bench/closed_loop.py says why)


def register(sub) -> None:
    p = sub.add_parser("bench", help="measure RTI step time, IPOPT speed-up, and where the "
                                     "time of a closed-loop run goes on each plant")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--set", action="append", default=[], metavar="nmpc.KEY=VALUE",
                   help="override an NMPC setting, e.g. nmpc.horizon_steps=60")
    p.add_argument("--skip-plant", action="store_true", help="NMPC only")
    p.add_argument("--plants", default=",".join(_default_plants()), metavar="A,B,...",
                   help="plants of the closed-loop decomposition (default: %(default)s)")
    p.add_argument("--duration", type=number(0.0, 3600.0, "s", low_open=True), default=20.0,
                   metavar="S",
                   help="simulated seconds of paper-drift per plant (default 20: activation "
                        "at 5 s and the first hold)")
    p.set_defaults(func=main)


def _default_plants():
    return DEFAULT_PLANTS


def main(args) -> int:
    data = apply_overrides({"nmpc": {}}, args.set)
    if set(data) != {"nmpc"}:
        raise ConfigError("--set: only nmpc.KEY=VALUE is accepted here")
    settings = build(NmpcSettings, data["nmpc"], "nmpc")
    plants = [s.strip() for s in args.plants.split(",")]
    unknown = [p for p in plants if p not in plant_names()]
    if not plants or unknown or "" in plants:
        raise ConfigError(f"--plants: unknown or empty plant in {args.plants!r} (registered: "
                          f"{', '.join(plant_names())})")
    progress = Progress("bench")
    result = {"load_average_1min": os.getloadavg()[0], "cpus": os.cpu_count()}
    result.update(bench_nmpc(settings, progress=progress))
    if not args.skip_plant:
        result.update(_plant_benchmarks(plants, args.duration, progress))
    progress.done()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    for k, v in result.items():
        if k != "closed_loop":
            print(f"{k:32s} {v}")
    for name, r in result.get("closed_loop", {}).items():
        print(f"\n{name}: paper-drift, {r['sim_s']:g} s simulated, {r['termination']}, "
              f"{r['real_time_factor_cpu']:.1f}x real time in CPU time "
              f"({r['real_time_factor']:.1f}x in wall time)")
        for key, label in CLOSED_LOOP_ROWS:
            v = r[key]
            print(f"  {label:42s} {'-' if v is None else f'{v:7.3f} s'}")
        ratio = r["closed_loop_over_parts"]
        print(f"  {'closed loop / (physics + NMPC compiled)':42s} "
              f"{'-' if ratio is None else f'{ratio:7.2f}'}")
    return 0


def _plant_benchmarks(plants: list[str], duration_s: float, progress) -> dict:
    out: dict = {"closed_loop": {}}
    for i, name in enumerate(plants):
        progress(0.9 + 0.1 * i / len(plants), f"{name}: plant alone, paper-drift")
        alone = plant_alone_factor(name)
        r = bench_closed_loop(name, duration_s=duration_s, figures=(i == 0))
        out["closed_loop"][name] = {"plant_alone_real_time_factor": alone, **r}
    if "mujoco" in out["closed_loop"]:  # the keys this command had before the decomposition
        mj = out["closed_loop"]["mujoco"]
        out["plant_real_time_factor"] = mj["plant_alone_real_time_factor"]
        out["closed_loop_real_time_factor"] = mj["real_time_factor"]
    return out
