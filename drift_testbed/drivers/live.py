"""A person (or a timed script standing in for one) at the wheel, in real time.

LiveDriver is a drift_testbed.drivers.Driver: the one closed loop
(drift_testbed.sim.loop) asks it for the driver's input once per controller
sample. Before answering it waits until the wall clock reaches the sample's time
(Pacer), then reads its input source (keyboard, gamepad or script) at that
instant and holds the value over the sample: a live driver cannot look ahead, so
its samples are exactly what a "hold" driver table replays (docs/drive.md).

Sources give a steering-wheel angle delta_d (rad, left +) and a pedal (%): the
driver's own inputs, which the controller maps exactly as for scripted drivers
(flooring the pedal in a turn activates the assisted controller, the wheel then
sets beta_ref = kappa_beta delta_d; centring it and lifting hands control back).
"""

from __future__ import annotations

import abc
import dataclasses
import math
import os
import queue
import time
from pathlib import Path

import numpy as np

from controller.errors import ConfigError
from controller.validation import check_fields, require, require_range
from drift_testbed.config import read_text_file
from drift_testbed.controllers.api import DriverInput
from drift_testbed.drivers.scripted import Driver
from drift_testbed.scenario import MAX_TABLE_POINTS, STEER_WHEEL_LOCK_RAD
from drift_testbed.sim.interrupt import interrupt_requested
from drift_testbed.sim.loop import EndRun
from drift_testbed.stats import timing_summary

# Recorded values are rounded before use, so the recording holds exactly what the
# controller got, in short numbers: 0.1 mrad (0.006 deg) of wheel and 0.01 % of pedal,
# far below what a person can set or a steering-angle sensor resolves (~1 mrad).
STEER_DECIMALS = 4
PEDAL_DECIMALS = 2


def quantise(steer_wheel_rad: float, throttle_pct: float) -> tuple[float, float]:
    """The wheel within its lock and the pedal within [0, 100] %, rounded (see above)."""
    s = min(max(float(steer_wheel_rad), -STEER_WHEEL_LOCK_RAD), STEER_WHEEL_LOCK_RAD)
    p = min(max(float(throttle_pct), 0.0), 100.0)
    s, p = round(s, STEER_DECIMALS), round(p, PEDAL_DECIMALS)
    return (0.0 if s == 0 else s), (0.0 if p == 0 else p)  # no -0.0 in a recording


# --- pacing ---------------------------------------------------------------------------------

PRIORITIES = ("realtime", "normal")
REALTIME_PRIORITY = 10  # of SCHED_FIFO's 1-99: above normal threads, below the kernel's own

@dataclasses.dataclass(frozen=True)
class PacingSettings:
    """| field | unit | meaning |
    | --- | --- | --- |
    | realtime_factor | - | simulated s per wall-clock s; 0: unpaced (as fast as it runs) |
    | late_threshold_ms | ms | a sample that starts later than this after its time is late |
    | resync_after_ms | ms | this far behind, the schedule restarts from now (after a stall) |
    | priority | - | "realtime": the loop's thread asks for SCHED_FIFO while paced; "normal" |
    """

    realtime_factor: float = 1.0
    late_threshold_ms: float = 1.0
    # A stall (a dragged window, a swapped-out process) would otherwise be caught up by
    # running flat out for as long as it lasted: a person cannot drive that.
    resync_after_ms: float = 250.0
    # On a busy machine a sleeping thread of normal priority wakes up to a few ms late
    # (measured here at load 5 on 2 cores: p99 3.3 ms; with SCHED_FIFO 0.24 ms). The
    # loop sleeps most of each sample, so a real-time class costs others little. Where
    # the OS refuses (no CAP_SYS_NICE / rtprio limit), the drive runs at normal priority
    # and its report says so.
    priority: str = "realtime"

    def __post_init__(self) -> None:
        check_fields(self)
        require(self.priority in PRIORITIES, self, "priority",
                f"must be one of {PRIORITIES}, got {self.priority!r}")
        require_range(self, "realtime_factor", 0.0, 100.0, unit="x",
                      why="0 is unpaced; beyond 100 x nobody watches")
        require_range(self, "late_threshold_ms", 0.0, 1000.0, low_open=True, unit="ms")
        require_range(self, "resync_after_ms", 1.0, 60_000.0, unit="ms")


SLEEP_SLICE_S = 0.1


class Pacer:
    """Waits until the wall clock reaches each sample's time and counts what went wrong:

    - late: a sample starting more than late_threshold_ms after its wall-clock time;
    - overrun: a sample whose work (from its start to the next sample's call: driver,
      controller, plant steps, viewer) took longer than a sample period of wall time.
    """

    def __init__(self, sample_time_s: float, settings: PacingSettings | None = None,
                 clock=time.perf_counter, sleep=time.sleep):
        self.settings = settings or PacingSettings()
        self.sample_time_s = sample_time_s
        self.clock, self.sleep = clock, sleep
        rtf = self.settings.realtime_factor
        self.period_s = sample_time_s / rtf if rtf > 0 else 0.0
        self._t0: float | None = None
        self._start: float | None = None
        self.lateness_s: list[float] = []
        self.work_s: list[float] = []
        self.late = 0
        self.overruns = 0
        self.resyncs = 0
        self.load_start = _load_average()
        self.priority = "normal"
        self._restore = None

    @property
    def paced(self) -> bool:
        return self.settings.realtime_factor > 0

    def wait(self, sample_index: int) -> None:
        now = self.clock()
        self._end_of_previous(now)
        if self._t0 is None:
            if self.paced and self.settings.priority == "realtime":
                self._raise_priority()
            now = self.clock()
            self._t0 = now
        target = self._t0 + sample_index * self.period_s
        if self.paced and target > now:
            now = self._sleep_until(target, now)
        lateness = max(0.0, now - target) if self.paced else 0.0
        self.lateness_s.append(lateness)
        if lateness > 1e-3 * self.settings.late_threshold_ms:
            self.late += 1
        if self.paced and lateness > 1e-3 * self.settings.resync_after_ms:
            self._t0 += lateness
            self.resyncs += 1
        self._start = now

    def _sleep_until(self, target: float, now: float) -> float:
        """Sleep to `target` in slices of at most SLEEP_SLICE_S, so that Ctrl-C (a flag
        the loop polls, sim.interrupt) ends a slow-paced drive within a slice instead of
        after the whole wait (a sample at 0.001 x waits 10 s). Returns the clock."""
        while target > now and not interrupt_requested():
            self.sleep(min(target - now, SLEEP_SLICE_S))
            now = self.clock()
        return now

    def _end_of_previous(self, now: float) -> None:
        if self._start is not None:
            work = now - self._start
            self.work_s.append(work)
            if self.paced and work > self.period_s:
                self.overruns += 1
            self._start = None

    def finish(self) -> None:
        """The end of the run: the last sample's work is measured now, the thread's
        priority restored."""
        self._end_of_previous(self.clock())
        if self._restore is not None:
            policy, param = self._restore
            try:
                os.sched_setscheduler(0, policy, param)
            except OSError:
                pass
            self._restore = None

    def _raise_priority(self) -> None:
        """SCHED_FIFO for the calling thread (the loop's; threads started before, such as
        the viewer's, keep theirs)."""
        try:
            previous = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(REALTIME_PRIORITY))
        except (AttributeError, OSError) as exc:
            self.priority = f"normal (real-time priority refused: {exc})"
            return
        self._restore = previous
        self.priority = f"realtime (SCHED_FIFO {REALTIME_PRIORITY})"

    def report(self) -> dict:
        n = len(self.lateness_s)
        late_ms = 1e3 * np.asarray(self.lateness_s, dtype=float)
        return {
            "paced": self.paced,
            "priority": self.priority,
            "realtime_factor": self.settings.realtime_factor,
            "samples": n,
            "late_threshold_ms": self.settings.late_threshold_ms,
            "late_samples": self.late if self.paced else None,
            "on_time_share": (1.0 - self.late / n) if (self.paced and n) else None,
            "overruns": self.overruns if self.paced else None,
            "resyncs": self.resyncs if self.paced else None,
            "lateness_ms": timing_summary(late_ms) if self.paced else None,
            "work_ms": timing_summary(1e3 * np.asarray(self.work_s, dtype=float)),
            "sample_period_ms": 1e3 * self.period_s if self.paced else None,
            "load_average_1min": {"start": self.load_start, "end": _load_average()},
            "cpus": os.cpu_count(),
        }


def _load_average() -> float | None:
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):  # not on every platform
        return None


# --- the driver -----------------------------------------------------------------------------

class DriveEnded(EndRun):
    """Raised from LiveDriver.sample when the drive must end (window closed, recording
    full, the person pressed the end key): the loop ends the run before the sample, so
    what was recorded is exactly what ran (termination "ended_by_driver")."""


class InputSource(abc.ABC):
    """Where a live driver's wheel and pedal come from."""

    name: str = "input"

    def start(self) -> None:  # noqa: B027 - optional
        """Before the first sample (open devices)."""

    @abc.abstractmethod
    def read(self, time_s: float) -> tuple[float, float]:
        """(steering-wheel angle rad, pedal %) at this sample."""

    def close(self) -> None:  # noqa: B027 - optional
        """After the last sample."""


class LiveDriver(Driver):
    """Paces the loop to the wall clock, reads the source, holds its value."""

    def __init__(self, source: InputSource, sample_time_s: float, pacer: Pacer | None = None,
                 stop_checks=()):
        self.source = source
        self.sample_time_s = sample_time_s
        self.pacer = pacer
        self.stop_checks = list(stop_checks)
        self.ended_by: str | None = None
        self.last: tuple[float, float] = (0.0, 0.0)

    def sample(self, time_s: float) -> DriverInput:
        for check in self.stop_checks:
            reason = check()
            if reason:
                self.ended_by = reason
                raise DriveEnded(reason)
        if self.pacer is not None:
            self.pacer.wait(int(round(time_s / self.sample_time_s)))
        steer, pedal = quantise(*self.source.read(time_s))
        self.last = (steer, pedal)
        return DriverInput(steer_wheel_rad=steer, throttle_pct=pedal,
                           held_steer_wheel_rad=steer, held_throttle_pct=pedal)


# --- script:FILE ----------------------------------------------------------------------------

SCRIPT_COLUMNS = ("time_s", "steer_wheel_rad", "throttle_pct")


@dataclasses.dataclass(frozen=True)
class InputScript:
    """A timed input script (docs/drive.md): rows of time, wheel angle and pedal, linear
    between rows and held after the last, read at each sample's own instant."""

    time_s: tuple[float, ...]
    steer_wheel_rad: tuple[float, ...]
    throttle_pct: tuple[float, ...]
    source: str = "script"

    @property
    def end_s(self) -> float:
        return self.time_s[-1]


def read_script(path: Path) -> InputScript:
    """Parse a script file; every problem is one ConfigError line naming file and row."""
    # a byte-order mark (many editors write one) is not part of the first row
    text = read_text_file(Path(path), "input script").removeprefix("\ufeff")
    times, steers, pedals = [], [], []
    first = True
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        where = f"{path}:{lineno}"
        cells = [c.strip() for c in line.replace(",", " ").split()]
        if cells == list(SCRIPT_COLUMNS):
            if not first:
                raise ConfigError(f"{where}: the header row may only be the first row")
            first = False
            continue
        first = False
        if len(cells) != 3:
            raise ConfigError(f"{where}: expected 3 columns ({', '.join(SCRIPT_COLUMNS)}), got "
                              f"{len(cells)}")
        try:
            t, s, p = (float(c) for c in cells)
        except ValueError:
            raise ConfigError(f"{where}: expected numbers, got {line[:60]!r}") from None
        if not all(math.isfinite(v) for v in (t, s, p)):
            raise ConfigError(f"{where}: values must be finite")
        if not 0.0 <= t <= 3600.0:
            raise ConfigError(f"{where}: time_s {t:g} outside [0, 3600] s")
        if times and t <= times[-1]:
            raise ConfigError(f"{where}: time_s {t:g} not after the previous row's "
                              f"{times[-1]:g} s (times must increase)")
        if abs(s) > STEER_WHEEL_LOCK_RAD:
            raise ConfigError(f"{where}: steer_wheel_rad {s:g} outside +/- 3 pi rad (the "
                              "wheel's lock)")
        if not 0.0 <= p <= 100.0:
            raise ConfigError(f"{where}: throttle_pct {p:g} outside [0, 100] %")
        times.append(t)
        steers.append(s)
        pedals.append(p)
        if len(times) > MAX_TABLE_POINTS:
            raise ConfigError(f"{path}: more than {MAX_TABLE_POINTS} rows")
    if not times:
        raise ConfigError(f"{path}: no input rows (format: {' '.join(SCRIPT_COLUMNS)} per "
                          "line, docs/drive.md)")
    return InputScript(tuple(times), tuple(steers), tuple(pedals), str(path))


class ScriptInput(InputSource):
    name = "script"

    def __init__(self, script: InputScript):
        self.script = script
        # arrays once: np.interp on the tuples converted them at every sample, which made
        # each sample's work grow with the script's length (11 ms at 75 000 rows)
        self._t = np.asarray(script.time_s, dtype=float)
        self._steer = np.asarray(script.steer_wheel_rad, dtype=float)
        self._pedal = np.asarray(script.throttle_pct, dtype=float)

    def read(self, time_s: float) -> tuple[float, float]:
        return (float(np.interp(time_s, self._t, self._steer)),
                float(np.interp(time_s, self._t, self._pedal)))


# --- keyboard -------------------------------------------------------------------------------

# GLFW key codes, as the MuJoCo viewer's key callback passes them. Arrow keys, Space,
# Home and End do nothing in the passive viewer itself; letters and digits toggle its
# rendering flags and geom groups, so they are not used.
KEY_RIGHT, KEY_LEFT, KEY_DOWN, KEY_UP = 262, 263, 264, 265
KEY_SPACE, KEY_HOME, KEY_END = 32, 268, 269


@dataclasses.dataclass(frozen=True)
class KeyboardSettings:
    """Keys move targets; the wheel and pedal follow them at limited rates.

    | field | unit | meaning |
    | --- | --- | --- |
    | steer_step_rad | rad | wheel target change per Left/Right press (or auto-repeat) |
    | steer_rate_radps | rad/s | how fast the wheel follows its target |
    | pedal_step_pct | % | pedal target change per Up/Down press |
    | pedal_rate_pctps | %/s | how fast the pedal follows its target |
    | steer_limit_rad | rad | largest wheel target |
    | steer_max_lead_rad | rad | how far the target may run ahead of the wheel |
    """

    # 0.25 rad of wheel = 0.05 rad of beta_ref (kappa_beta = -0.2): the paper's requests
    # (1.25 to 2.5 rad) are 5 to 10 presses, a change between them one or two.
    steer_step_rad: float = 0.25
    # 1.5 rad/s: centring 1.5 rad takes 1 s, like the timeline's 3 s hand-back ramp but
    # brisker; fast enough to catch a slide, slow enough that one press is no jerk.
    steer_rate_radps: float = 1.5
    pedal_step_pct: float = 25.0
    # 200 %/s: flooring the pedal takes 0.5 s, about what a foot does.
    pedal_rate_pctps: float = 200.0
    steer_limit_rad: float = 3.0
    # Holding a key auto-repeats (~30 presses/s): without a bound the target would run
    # to the limit and the wheel keep turning long after the key is let go. Three steps:
    # quick taps up to 6/s all count, a released key stops the wheel within 0.5 s.
    steer_max_lead_rad: float = 0.75

    def __post_init__(self) -> None:
        check_fields(self)
        require_range(self, "steer_step_rad", 0.0, 3.0, low_open=True, unit="rad")
        require_range(self, "steer_rate_radps", 0.0, 20.0, low_open=True, unit="rad/s")
        require_range(self, "pedal_step_pct", 0.0, 100.0, low_open=True, unit="%")
        require_range(self, "pedal_rate_pctps", 0.0, 10_000.0, low_open=True, unit="%/s")
        require_range(self, "steer_limit_rad", 0.0, STEER_WHEEL_LOCK_RAD, low_open=True,
                      unit="rad")
        require_range(self, "steer_max_lead_rad", 0.0, 2 * STEER_WHEEL_LOCK_RAD,
                      low_open=True, unit="rad")


KEY_HELP = ("Left/Right: wheel  Up/Down: pedal  Space: floor it  Home: centre wheel  "
            "End: lift  (close the window to end)")


def rate_limited(value: float, target: float, max_step: float) -> float:
    return value + min(max(target - value, -max_step), max_step)


class KeyboardInput(InputSource):
    """Key presses (from the viewer's thread) move targets; each sample the wheel and
    pedal move towards them at the configured rates (sample time steps, so a
    recording does not depend on how fast frames came)."""

    name = "keyboard"

    def __init__(self, settings: KeyboardSettings | None = None):
        self.settings = settings or KeyboardSettings()
        self._keys: queue.SimpleQueue[int] = queue.SimpleQueue()
        self.target_steer = 0.0
        self.target_pedal = 0.0
        self.steer = 0.0
        self.pedal = 0.0
        self._last_t: float | None = None

    def press(self, keycode: int) -> None:
        """The viewer's key_callback (any thread)."""
        self._keys.put(int(keycode))

    def set_initial(self, steer_wheel_rad: float, throttle_pct: float) -> None:
        self.target_steer = self.steer = steer_wheel_rad
        self.target_pedal = self.pedal = throttle_pct

    def _apply(self, key: int) -> None:
        s = self.settings
        lead = s.steer_max_lead_rad
        if key == KEY_LEFT:
            self.target_steer = min(self.target_steer + s.steer_step_rad, self.steer + lead)
        elif key == KEY_RIGHT:
            self.target_steer = max(self.target_steer - s.steer_step_rad, self.steer - lead)
        elif key == KEY_HOME:
            self.target_steer = 0.0
        elif key == KEY_UP:
            self.target_pedal += s.pedal_step_pct
        elif key == KEY_DOWN:
            self.target_pedal -= s.pedal_step_pct
        elif key == KEY_SPACE:
            self.target_pedal = 100.0
        elif key == KEY_END:
            self.target_pedal = 0.0
        self.target_steer = min(max(self.target_steer, -s.steer_limit_rad), s.steer_limit_rad)
        self.target_pedal = min(max(self.target_pedal, 0.0), 100.0)

    def read(self, time_s: float) -> tuple[float, float]:
        while True:
            try:
                self._apply(self._keys.get_nowait())
            except queue.Empty:
                break
        dt = 0.0 if self._last_t is None else max(time_s - self._last_t, 0.0)
        self._last_t = time_s
        s = self.settings
        self.steer = rate_limited(self.steer, self.target_steer, s.steer_rate_radps * dt)
        self.pedal = rate_limited(self.pedal, self.target_pedal, s.pedal_rate_pctps * dt)
        return self.steer, self.pedal
