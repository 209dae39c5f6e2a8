"""`drift-testbed phase-plane`: beta-r portrait of the uncontrolled single-track model."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from controller.errors import ConfigError
from controller.phase_plane import phase_portrait
from drift_testbed.commands import model_choice
from drift_testbed.commands.args import number, output_file
from drift_testbed.commands.args import path as args_path
from drift_testbed.run_folder import (
    interrupted_note,
    open_run_folder,
    read_metrics,
    read_timeseries,
)
from drift_testbed.scenario import MAX_DURATION_S, MAX_SPEED_MPS, STEER_WHEEL_LOCK_RAD

FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def register(sub) -> None:
    p = sub.add_parser("phase-plane", help="beta-r phase portrait at fixed speed and inputs")
    p.add_argument("--speed", type=number(1.0, MAX_SPEED_MPS, "m/s", low_open=True),
                   help="speed V held fixed [m/s], in (1, 100]")
    p.add_argument("--steer", type=number(-STEER_WHEEL_LOCK_RAD, STEER_WHEEL_LOCK_RAD, "rad"),
                   help="steering-wheel angle delta_w [rad], within the 3 pi lock")
    p.add_argument("--throttle", type=number(-100.0, 100.0, "%"),
                   help="throttle tau [%%], in [-100, 100]")
    p.add_argument("--from", dest="run_dir", type=args_path, default=None,
                   help="take V, delta_w, tau and the state from a finished run's timeseries.csv")
    p.add_argument("--at", type=number(0.0, MAX_DURATION_S, "s"), default=None,
                   help="time in that run [s]")
    p.add_argument("--lambda", dest="lam", type=number(0.0, 1.0), default=0.9,
                   help="activation sensitivity for the lambda r_ss,max line, in [0, 1]")
    model_choice.add_argument(p, default=None,
                              also="the run's with --from, else assisted")
    p.add_argument("--out", type=args_path, required=True,
                   help="figure to write (.png, .pdf, .svg), or a folder: FOLDER/phase_plane.png")
    p.set_defaults(func=main)


def _from_run(run_dir: Path, at: float) -> tuple[dict, bool]:
    """(the row at `at`, whether the run was interrupted) of a complete run folder."""
    command = "phase-plane --from"
    folder = open_run_folder(run_dir, command, kinds=("drift",))
    cols = ("time_s", "speed_mps", "sideslip_rad", "yaw_rate_radps", "applied_steer_rad",
            "applied_throttle_pct")
    ts = read_timeseries(run_dir, command, required=cols)
    metrics = read_metrics(run_dir, command)
    folder.verify(command)
    note = interrupted_note(folder, "phase-plane", metrics)
    if note:
        print(note, file=sys.stderr)
    t = ts["time_s"]
    if not t[0] <= at <= t[-1]:
        raise ConfigError(f"--at {at:g}: outside the run ({t[0]:g} .. {t[-1]:g} s)")
    i = int(abs(t - at).argmin())
    row = {c: float(ts[c][i]) for c in cols}
    bad = [c for c, v in row.items() if not math.isfinite(v)]
    if bad:
        raise ConfigError(f"phase-plane --from {run_dir}: no {', '.join(bad)} at t = "
                          f"{row['time_s']:g} s")
    return row, folder.interrupted


def _run_controller(run_dir: Path) -> str | None:
    """The controller a run folder's metrics.json names (None if it names none)."""
    name = read_metrics(run_dir, "phase-plane --from").get("controller")
    return name if isinstance(name, str) else None


def main(args) -> int:
    out = args.out / "phase_plane.png" if args.out.is_dir() else args.out
    output_file(out, FIGURE_SUFFIXES)
    state = None
    title = ""
    if args.run_dir is not None:
        if args.at is None:
            raise ConfigError("--from needs --at TIME")
        if any(v is not None for v in (args.speed, args.steer, args.throttle)):
            raise ConfigError("--from takes V, delta_w and tau from the run: leave out "
                              "--speed, --steer and --throttle")
        row, interrupted = _from_run(args.run_dir, args.at)
        speed, steer, throttle = (row["speed_mps"], row["applied_steer_rad"],
                                  row["applied_throttle_pct"])
        if not 1.0 < speed <= MAX_SPEED_MPS:
            raise ConfigError(f"phase-plane --from: V = {speed:g} m/s at t = "
                              f"{row['time_s']:g} s is outside (1, {MAX_SPEED_MPS:g}] m/s")
        state = (row["sideslip_rad"], row["yaw_rate_radps"])
        title = (f"{args.run_dir.name}: t = {row['time_s']:g} s"
                 + (" (an interrupted run)" if interrupted else ""))
    else:
        if args.at is not None:
            raise ConfigError("--at needs --from DIR")
        if None in (args.speed, args.steer, args.throttle):
            raise ConfigError("give --speed, --steer and --throttle, or --from DIR --at TIME")
        speed, steer, throttle = args.speed, args.steer, args.throttle
    controller = args.controller or (_run_controller(args.run_dir) if args.run_dir else None)
    controller = controller or model_choice.DEFAULT_CONTROLLER
    vehicle = model_choice.controller_vehicle(controller, {})
    model = model_choice.describe(controller, vehicle)
    portrait = phase_portrait(vehicle, speed, steer, throttle, args.lam)
    title = f"{title}\n{model}" if title else model
    out.parent.mkdir(parents=True, exist_ok=True)
    # imported here, not at the top: it loads matplotlib, which made building the CLI's
    # parser (every command, `--help` too) 5.1-5.9 s -> 7.7-8.9 s (measured, loaded machine)
    from drift_testbed.viz.plots import phase_plane_figure

    phase_plane_figure(out, portrait, state, title)
    print(model)
    for e in portrait.equilibria:
        print(f"{e['kind']:8s} beta = {e['sideslip_rad']:+.4f} rad, r = "
              f"{e['yaw_rate_radps']:+.4f} rad/s")
    print(f"wrote {out}")
    return 0
