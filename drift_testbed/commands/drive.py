"""`drift-testbed drive [SCENARIO] --input keyboard|gamepad|script:FILE`: drive it yourself.

Real time (1 kHz plant, 100 Hz controller, paced to the wall clock), in the MuJoCo
viewer (chase camera, overlay) or --headless; the drive is saved as a scenario
(DIR/drive.toml) that `drift-testbed run` replays sample for sample. Keys, the
gamepad mapping and the script format: docs/drive.md.
"""

from __future__ import annotations

import sys

from controller.errors import ConfigError
from drift_testbed import scenario as scenario_mod
from drift_testbed.commands import args as options
from drift_testbed.drivers.gamepad import GamepadInput, GamepadSettings
from drift_testbed.drivers.live import PacingSettings
from drift_testbed.events import Termination
from drift_testbed.progress import Progress
from drift_testbed.runs.drift import run_health
from drift_testbed.runs.drive import base_scenario_data, drive, parse_input
from drift_testbed.scenario import MAX_DURATION_S
from drift_testbed.sim import interrupt
from drift_testbed.tasks.api import verdict_line
from drift_testbed.viz.rerun.observer import make_observer


def register(sub) -> None:
    p = options.add_command(
        sub, "drive", "drive it yourself in real time (viewer + keyboard/gamepad, or a "
                      "script); the drive is saved as a scenario",
        options.docstring_body(__doc__))
    p.add_argument("scenario", metavar="SCENARIO", nargs="?", default="paper-drift",
                   help="base scenario: plant, controller, settings and start (default "
                        "paper-drift; its driver tables are not used)")
    p.add_argument("--input", default="keyboard", metavar="keyboard|gamepad|script:FILE",
                   help="where the wheel and pedal come from (default keyboard)")
    p.add_argument("--headless", action="store_true",
                   help="no viewer window (script or gamepad input)")
    p.add_argument("--duration", type=options.number(0.0, MAX_DURATION_S, "s", low_open=True),
                   default=None, metavar="S",
                   help="simulated seconds (default: a script's end; live input: 600 s or "
                        "until the window is closed)")
    p.add_argument("--realtime-factor", type=options.number(0.0, 100.0, "x"), default=1.0,
                   metavar="F", help="simulated seconds per wall-clock second (default 1; "
                                     "0: unpaced, as fast as it runs)")
    p.add_argument("--priority", choices=("realtime", "normal"), default="realtime",
                   help="realtime (default): the loop thread asks for SCHED_FIFO while paced, "
                        "and runs normally where that is refused")
    options.add_scenario_arguments(
        p, "drive", set_help="override a base-scenario field (repeatable)",
        plant_help="drive another registered plant (drift-testbed list --plants)")
    p.add_argument("--controller", default=None, metavar="NAME",
                   help="another registered controller (e.g. driver: no assistance)")
    p.add_argument("--sync-every", type=options.integer(1, 100), default=2, metavar="N",
                   help="viewer frame every N controller samples (default 2: 50 frames/s)")
    p.add_argument("--spawn", action="store_true", help="also stream to a new Rerun viewer")
    p.add_argument("--connect", default=None, metavar="URL",
                   help="also stream to a running Rerun viewer")
    p.add_argument("--gamepad-index", type=options.integer(0, 15), default=0, metavar="N")
    p.add_argument("--gamepad-steer-axis", type=options.integer(0, 31), default=0, metavar="N",
                   help="axis for the wheel (default 0, left stick x)")
    p.add_argument("--gamepad-throttle-axis", type=options.integer(0, 31), default=5, metavar="N",
                   help="axis for the pedal, a trigger from -1 to 1 (default 5, right "
                        "trigger)")
    p.add_argument("--no-plots", action="store_true", help="skip the run's figures")
    options.add_quiet_argument(p)
    p.set_defaults(func=main)


def main(args) -> int:
    spec = parse_input(args.input)
    if spec.kind == "keyboard" and args.headless:
        raise ConfigError("--input keyboard reads keys through the viewer window: drop "
                          "--headless, or use --input script:FILE or gamepad")
    notes: list[str] = []
    data, source_name = base_scenario_data(args.scenario, args.set, args.plant,
                                           args.controller, notes)
    for note in notes:
        print(f"drift-testbed drive: note: {note}", file=sys.stderr)
    name = data.get("name") if isinstance(data.get("name"), str) else "scenario"
    scenario_mod.check_name(name)  # it names the default folder: a name, never a path
    out = options.scenario_output_folder(args, "drive", name)
    source = None
    if spec.kind == "gamepad":
        source = GamepadInput(GamepadSettings(index=args.gamepad_index,
                                              steer_axis=args.gamepad_steer_axis,
                                              throttle_axis=args.gamepad_throttle_axis))
    progress = Progress(f"drive {name}", enabled=not args.quiet and args.headless)
    res = drive(data, source_name, spec, out, headless=args.headless,
                duration_s=args.duration,
                pacing=PacingSettings(realtime_factor=args.realtime_factor,
                                      priority=args.priority),
                source=source, rerun_observer=_rerun(args), sync_every=args.sync_every,
                plots=not args.no_plots, progress=progress)
    progress.done()
    return report(res)


def _rerun(args):
    if not (args.spawn or args.connect):
        return None
    try:
        return make_observer(spawn=args.spawn, connect=args.connect)
    except (ConfigError, ImportError) as exc:
        print(f"drift-testbed drive: warning: Rerun streaming disabled: {exc}",
              file=sys.stderr)
        return None


def report(res) -> int:
    m = res.metrics
    rt = m["drive"]["realtime"]
    end = res.ended_by or m["termination"]
    act = m["activated_at_s"]
    print(f"{m['plant']}: {m['sim_duration_s']:.2f} s driven, ended: {end}; activated at "
          f"{'never' if act is None else f'{act:.2f} s'}, spun out {m['spun_out']}")
    print(verdict_line(m["verdict"]))
    load = rt["load_average_1min"]
    if rt["paced"]:
        print(f"real time ({rt['realtime_factor']:g}x): {rt['samples']} samples, "
              f"{100 * rt['on_time_share']:.2f} % on time ({rt['late_samples']} started "
              f"> {rt['late_threshold_ms']:g} ms late), {rt['overruns']} overruns (work > "
              f"{rt['sample_period_ms']:.1f} ms), {rt['resyncs']} resyncs; work median "
              f"{rt['work_ms']['median']:.2f} ms, p99 {rt['work_ms']['p99']:.2f} ms; priority "
              f"{rt['priority']}; load average {_num(load['start'])} -> {_num(load['end'])} "
              f"on {rt['cpus']} CPUs")
    else:
        print(f"unpaced: {rt['samples']} samples, work median {rt['work_ms']['median']:.2f} "
              f"ms, p99 {rt['work_ms']['p99']:.2f} ms")
    print(f"wrote {res.out}/{res.recorded_path.name} (replay: drift-testbed run "
          f"{res.recorded_path}), timeseries.csv, metrics.json, states.npz")
    if res.termination is Termination.INTERRUPTED:
        return interrupt.exit_code()  # Ctrl-C or SIGTERM: the files of what ran are written
    if res.termination is Termination.ENDED_BY_DRIVER:
        return 0  # the person ended it (window, end key) or the recording filled up
    code, reason = run_health(m)
    if reason:
        print(f"drift-testbed drive: run failed: {reason}", file=sys.stderr)
    return code


def _num(value) -> str:
    return "?" if value is None else f"{value:.2f}"
