"""`drift-testbed replay DIR --record FILE.rrd`: a Rerun recording from a finished run's files."""

from __future__ import annotations

import sys

from drift_testbed.commands.args import integer, output_file
from drift_testbed.commands.args import path as args_path
from drift_testbed.run_folder import (
    interrupted_note,
    open_run_folder,
    read_json_object,
    read_metrics,
    read_states,
    read_timeseries,
)
from drift_testbed.viz.rerun.common import DEFAULT_SCENE_EVERY
from drift_testbed.viz.rerun.replay import replay


def register(sub) -> None:
    p = sub.add_parser("replay", help="build a Rerun recording (.rrd) from a finished run folder")
    p.add_argument("run_dir", type=args_path, metavar="DIR",
                   help="folder written by `drift-testbed run` (timeseries.csv, states.npz)")
    p.add_argument("--record", type=args_path, default=None, metavar="FILE.rrd",
                   help="recording to write (default: DIR/recording.rrd)")
    p.add_argument("--scene-every", type=integer(1, 1000), default=None, metavar="N",
                   help="log the 3D scene every N-th controller sample (default 4)")
    p.set_defaults(func=main)


def main(args) -> int:
    # a broken, foreign or incomplete folder is refused here, in one line, before a
    # recording is opened: first its completion record, then each file's content, then
    # each file against the record (a file cut or changed after the run)
    folder = open_run_folder(args.run_dir, "replay", kinds=("drift",))
    # the car's state (and its pose where the file has one): what every recording draws,
    # so an empty, NaN or absurd cell there is a broken file
    state = ("speed_mps", "sideslip_rad", "yaw_rate_radps")
    read_timeseries(args.run_dir, "replay", required=("time_s", *state),
                    finite=(*state, "x_m", "y_m", "heading_rad"))
    metrics = read_metrics(args.run_dir, "replay")
    read_states(args.run_dir, "replay")
    if (args.run_dir / "plant.json").exists():
        read_json_object(args.run_dir / "plant.json", "replay", "plant record")
    folder.verify("replay")
    note = interrupted_note(folder, "replay", metrics)
    if note:
        print(note, file=sys.stderr)
    out = output_file(args.record or args.run_dir / "recording.rrd", (".rrd",), "--record")
    summary = replay(args.run_dir, out, scene_every=args.scene_every or DEFAULT_SCENE_EVERY)
    car = (summary["car"] if summary["has_car"] else "no qpos in states.npz: box car"
           if (args.run_dir / "states.npz").is_file() else "no states.npz: box car")
    print(f"wrote {out}: {summary['samples']} samples, {summary['scene_frames']} scene frames, "
          f"{summary['events']} events, {summary['plans']} NMPC plans, "
          f"{'wheel data' if summary['wheels'] else 'no wheel data'} ({car})"
          + ("; an incomplete run: interrupted" if folder.interrupted else ""))
    return 0
