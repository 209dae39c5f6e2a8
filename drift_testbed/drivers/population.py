"""A population of simulated drivers: seeded perturbations of a scenario's timeline.

Each simulated driver follows the scenario's nominal [driver] tables (the plan:
approach, floor the pedal, hold drift requests, hand back) the way a person
would, imperfectly. Driver i draws its behaviours from default_rng([seed, i]), so
driver i is the same whatever the population size, and is expressed as scenario
overrides (driver.* tables, the scored hold windows, the plant seed): a sweep run.

Behaviours (DriverModel holds every number, with the reasons next to the defaults;
docs/population.md has the table):
- reaction delay: every input after t = 0 happens later (lognormal, median 0.25 s);
- steering bandwidth: the wheel follows the plan through a first-order lag (0.5-3 Hz);
- steering noise: white noise before the lag, sd after it 0-5 % of the planned wheel
  angle plus 0.005 rad (motor noise grows with the command);
- sideslip requests: each held level x uniform(0.8, 1.2), each change between levels
  moved by normal(0, 0.75 s) (clipped, every level kept >= 3 s);
- early or late full throttle: the flooring moved by normal(0, 0.5 s), clipped at
  +/- 1.5 s; the pedal stroke takes 0.05-0.4 s;
- lifting mid-drift (probability 0.2): the pedal to 0-60 % for 0.3-1.5 s;
- wrong-way steer (probability 0.1): the wheel to -(0.3-1.0) x the held level for
  0.2-0.8 s inside one held request, whose hold window is split around it.

The steering table is the lagged, noisy signal sampled every table_step_s; the
pedal table is the nominal one with its points moved and the lift inserted. Both
are "linear" tables. Because noise makes the wheel never exactly constant, the
scored hold windows (DriverTable.hold_windows_s) are the plan's held requests
(moved by the timing draws and the delay), not the table's flat stretches.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controller.errors import ConfigError
from controller.validation import check_fields, require, require_range
from drift_testbed.scenario import STEER_WHEEL_LOCK_RAD

# Held levels shorter than this after the timing draws would leave nothing to score
# (the metric skips 2 s after each change) or no drift to speak of.
MIN_LEVEL_S = 3.0


@dataclasses.dataclass(frozen=True)
class DriverModel:
    """The distributions of the simulated drivers (see the module docstring); times in
    s, angles in rad, pedal in %, probabilities and fractions in [0, 1]. Pairs
    *_min / *_max bound uniform draws; *_sd_s are normal sds (clipped); the reaction
    delay is lognormal (median, log-sd) capped at reaction_delay_max_s;
    table_step_s is the steering table's time step."""

    # Reaction times of drivers to expected cues are 0.2-0.5 s, to surprises 0.7-1.5 s
    # (Green 2000, "How long does it take to stop?"); a lognormal is the usual shape.
    # The plan's cues are expected, so median 0.25 s, at most 1 s.
    reaction_delay_median_s: float = 0.25
    reaction_delay_log_sd: float = 0.4
    reaction_delay_max_s: float = 1.0
    # Human steering bandwidth is about 0.5 Hz (relaxed) to 2-3 Hz (alert, expert):
    # the crossover region of McRuer's human-operator model.
    steer_bandwidth_min_hz: float = 0.5
    steer_bandwidth_max_hz: float = 3.0
    # Motor noise grows with the command (signal-dependent noise, Harris & Wolpert 1998):
    # sd = rel x |planned wheel angle| + floor, rel uniform in [0, steer_noise_max_rel].
    # At the paper's 1.5 rad hold at most 0.075 rad (4.3 deg, 0.015 rad of beta_ref);
    # a centred wheel shakes by the floor only, well inside the hand-back's 0.05 rad
    # (a constant 0.08 rad would keep any driver from ever handing back).
    steer_noise_max_rel: float = 0.05
    steer_noise_floor_rad: float = 0.005
    # A person asking for "that drift again" lands within about a fifth of it.
    request_amplitude_spread: float = 0.2
    request_timing_sd_s: float = 0.75
    # Flooring the pedal half a second early or late is already a clear mistake; 1.5 s
    # (3 sd) is the worst a driver following the plan does.
    throttle_timing_sd_s: float = 0.5
    pedal_stroke_min_s: float = 0.05
    pedal_stroke_max_s: float = 0.4
    # Lifting in a drift (fear, a habit from front-drive cars) is common among
    # non-experts; one in five drivers does it once.
    lift_probability: float = 0.2
    lift_level_max_pct: float = 60.0
    lift_duration_min_s: float = 0.3
    lift_duration_max_s: float = 1.5
    # "Occasional": one driver in ten steers the wrong way (into the slide, or a
    # reflex counter-steer the controller already gives) for a moment.
    wrong_way_probability: float = 0.1
    wrong_way_fraction_min: float = 0.3
    wrong_way_fraction_max: float = 1.0
    wrong_way_duration_min_s: float = 0.2
    wrong_way_duration_max_s: float = 0.8
    # 20 Hz: well above the fastest lag (3 Hz) and the noise it passes; a 46 s run is
    # about 900 points a table.
    table_step_s: float = 0.05

    def __post_init__(self) -> None:
        check_fields(self)
        require_range(self, "reaction_delay_median_s", 0.0, 2.0, unit="s")
        require_range(self, "reaction_delay_log_sd", 0.0, 2.0)
        require_range(self, "reaction_delay_max_s", 0.0, 5.0, unit="s")
        require_range(self, "steer_bandwidth_min_hz", 0.0, 50.0, low_open=True, unit="Hz")
        require_range(self, "steer_bandwidth_max_hz", 0.0, 50.0, low_open=True, unit="Hz")
        require(self.steer_bandwidth_min_hz <= self.steer_bandwidth_max_hz, self,
                "steer_bandwidth_max_hz", "must be >= steer_bandwidth_min_hz")
        require_range(self, "steer_noise_max_rel", 0.0, 1.0)
        require_range(self, "steer_noise_floor_rad", 0.0, 0.5, unit="rad")
        require_range(self, "request_amplitude_spread", 0.0, 0.9)
        require_range(self, "request_timing_sd_s", 0.0, 5.0, unit="s")
        require_range(self, "throttle_timing_sd_s", 0.0, 5.0, unit="s")
        require_range(self, "pedal_stroke_min_s", 0.01, 2.0, unit="s")
        require_range(self, "pedal_stroke_max_s", 0.01, 2.0, unit="s")
        require(self.pedal_stroke_min_s <= self.pedal_stroke_max_s, self,
                "pedal_stroke_max_s", "must be >= pedal_stroke_min_s")
        for name in ("lift_probability", "wrong_way_probability"):
            require_range(self, name, 0.0, 1.0)
        require_range(self, "lift_level_max_pct", 0.0, 100.0, unit="%")
        for lo, hi in (("lift_duration_min_s", "lift_duration_max_s"),
                       ("wrong_way_duration_min_s", "wrong_way_duration_max_s"),
                       ("wrong_way_fraction_min", "wrong_way_fraction_max")):
            require_range(self, lo, 0.0, 10.0, low_open=True)
            require_range(self, hi, 0.0, 10.0, low_open=True)
            require(getattr(self, lo) <= getattr(self, hi), self, hi, f"must be >= {lo}")
        require_range(self, "table_step_s", 0.005, 1.0, unit="s")


@dataclasses.dataclass(frozen=True)
class SimulatedDriver:
    """One drawn driver: its behaviours (for statistics) and its tables (for the run)."""

    index: int
    plant_seed: int
    behaviour: dict
    steer_time_s: tuple[float, ...]
    steer_wheel_rad: tuple[float, ...]
    throttle_time_s: tuple[float, ...]
    throttle_pct: tuple[float, ...]
    hold_windows_s: tuple[tuple[float, float], ...]

    def scenario_patch(self) -> dict:
        """The scenario fields that make a scenario this driver's run, as data
        (drift_testbed.config.apply_patch): its [driver] tables and the plant seed."""
        return {"driver": {"interpolation": "linear",
                           "steer_time_s": [float(v) for v in self.steer_time_s],
                           "steer_wheel_rad": [float(v) for v in self.steer_wheel_rad],
                           "throttle_time_s": [float(v) for v in self.throttle_time_s],
                           "throttle_pct": [float(v) for v in self.throttle_pct],
                           "hold_windows_s": [[a, b] for a, b in self.hold_windows_s]},
                "seed": self.plant_seed}


# --- the plan's structure -------------------------------------------------------------------

def _levels(times, values) -> list[list[int]]:
    """Constant stretches of a linear table as [first point, last point] index pairs
    (equal consecutive values merged)."""
    out: list[list[int]] = []
    for i in range(len(times) - 1):
        if values[i] == values[i + 1]:
            if out and out[-1][1] == i:
                out[-1][1] = i + 1
            else:
                out.append([i, i + 1])
    return out


def draw_driver(model: DriverModel, nominal, full_throttle_pct: float, steer_tol_rad: float,
                duration_s: float, seed: int, index: int) -> SimulatedDriver:
    """Driver `index` of the population with base `seed` (nominal: a DriverTable)."""
    if nominal.interpolation != "linear":
        raise ConfigError("population: the scenario's [driver] tables must be 'linear' "
                          "(a timeline to perturb, not a recorded drive)")
    rng = np.random.default_rng([seed, index])
    b: dict = {}
    # every draw happens, used or not, so one behaviour's draws never shift another's
    delay = min(float(model.reaction_delay_median_s
                      * math.exp(model.reaction_delay_log_sd * rng.standard_normal())),
                model.reaction_delay_max_s)
    bandwidth = float(rng.uniform(model.steer_bandwidth_min_hz, model.steer_bandwidth_max_hz))
    noise_rel = float(rng.uniform(0.0, model.steer_noise_max_rel))
    throttle_shift = float(np.clip(rng.normal(0.0, model.throttle_timing_sd_s),
                                   -3 * model.throttle_timing_sd_s,
                                   3 * model.throttle_timing_sd_s))
    stroke = float(rng.uniform(model.pedal_stroke_min_s, model.pedal_stroke_max_s))
    lift = bool(rng.random() < model.lift_probability)
    lift_level = float(rng.uniform(0.0, model.lift_level_max_pct))
    lift_duration = float(rng.uniform(model.lift_duration_min_s, model.lift_duration_max_s))
    lift_where = float(rng.random())
    wrong = bool(rng.random() < model.wrong_way_probability)
    wrong_fraction = float(rng.uniform(model.wrong_way_fraction_min,
                                       model.wrong_way_fraction_max))
    wrong_duration = float(rng.uniform(model.wrong_way_duration_min_s,
                                       model.wrong_way_duration_max_s))
    wrong_which, wrong_where = float(rng.random()), float(rng.random())
    amp_draws = rng.uniform(1 - model.request_amplitude_spread,
                            1 + model.request_amplitude_spread, size=64)
    shift_draws = np.clip(rng.normal(0.0, model.request_timing_sd_s, size=64),
                          -2 * model.request_timing_sd_s, 2 * model.request_timing_sd_s)
    noise = rng.standard_normal(int(math.ceil(duration_s / model.table_step_s)) + 2)
    plant_seed = int(rng.integers(2**31 - 1))

    # steering plan: amplitudes of the held requests, timing of the changes
    st = list(map(float, nominal.steer_time_s))
    sv = list(map(float, nominal.steer_wheel_rad))
    levels = _levels(st, sv)
    requests = [lv for lv in levels if abs(sv[lv[0]]) > steer_tol_rad]
    amps = []
    for j, (i0, i1) in enumerate(requests):
        a = float(amp_draws[j % 64])
        amps.append(a)
        for i in range(i0, i1 + 1):
            sv[i] *= a
    shifts = []
    for k, i in enumerate(range(len(st) - 1)):
        if sv[i] == sv[i + 1] or (i == 0 and st[0] == 0.0):
            continue  # a held level, or the approach ramp (timed against the pedal)
        before = next((lv for lv in levels if lv[1] == i), None)
        after = next((lv for lv in levels if lv[0] == i + 1), None)
        lo, hi = -math.inf, math.inf
        if before is not None:
            length = st[before[1]] - st[before[0]]
            lo = -(length - min(MIN_LEVEL_S, length))
        elif i > 0:
            lo = -(st[i] - st[i - 1]) / 2
        if after is not None:
            length = st[after[1]] - st[after[0]]
            hi = length - min(MIN_LEVEL_S, length)
        elif i + 2 < len(st):
            hi = (st[i + 2] - st[i + 1]) / 2
        else:
            hi = max(0.0, duration_s - 1.0 - st[i + 1])
        d = float(np.clip(shift_draws[k % 64], lo, hi))
        shifts.append(d)
        st[i] += d
        st[i + 1] += d
    # the held requests as [start, end] on the plan's clock
    held = [[st[i0], st[i1], sv[i0]] for i0, i1 in requests]

    # wrong-way steer: inside one held request of at least 3 s
    wrong_span = None
    long_enough = [h for h in held if h[1] - h[0] >= MIN_LEVEL_S]
    if wrong and long_enough:
        h = long_enough[min(int(wrong_which * len(long_enough)), len(long_enough) - 1)]
        room = h[1] - h[0] - wrong_duration - 1.5
        if room > 0:
            t0 = h[0] + 1.0 + wrong_where * room
            wrong_span = (t0, t0 + wrong_duration, -wrong_fraction * h[2])

    # pedal: the flooring moved, the stroke set, a lift inserted; then the delay
    pt = list(map(float, nominal.throttle_time_s))
    pv = list(map(float, nominal.throttle_pct))
    floor = next((i for i, p in enumerate(pv) if p >= full_throttle_pct), None)
    floor_time = None
    if floor is not None and floor > 0:
        lo = pt[floor - 2] + stroke + 0.01 if floor >= 2 else stroke
        hi = pt[floor + 1] - 0.5 if floor + 1 < len(pt) else duration_s - 1.0
        new_floor = float(np.clip(pt[floor] + throttle_shift, lo, max(lo, hi)))
        throttle_shift = new_floor - pt[floor]
        pt[floor] = new_floor
        pt[floor - 1] = new_floor - stroke
        floor_time = new_floor
    lift_span = None
    if lift and floor is not None:
        release = next((i for i in range(floor + 1, len(pv)) if pv[i] < full_throttle_pct),
                       None)
        end = pt[release - 1] if release is not None else duration_s
        first, last = pt[floor] + 2.0, end - 1.0 - lift_duration - 0.1 - stroke
        if last > first:
            t0 = first + lift_where * (last - first)
            lift_span = (t0, t0 + 0.1 + lift_duration)
            # the pedal drops in 0.1 s, stays, and is floored again in the driver's stroke
            extra = [(t0, full_throttle_pct), (t0 + 0.1, lift_level),
                     (t0 + 0.1 + lift_duration, lift_level),
                     (t0 + 0.1 + lift_duration + stroke, full_throttle_pct)]
            points = sorted([*zip(pt, pv, strict=True), *extra])
            pt, pv = [p[0] for p in points], [p[1] for p in points]
    pt = [t if t == 0.0 else t + delay for t in pt]
    pt, pv = _strictly_increasing(pt, pv)

    # steering signal: plan (with the wrong-way pulse) -> delay -> noise -> lag
    dt = model.table_step_s
    n = int(math.floor(duration_s / dt + 1e-9)) + 1
    times = np.arange(n) * dt
    plan = np.interp(times - delay, st, sv)
    if wrong_span is not None:
        inside = (times - delay >= wrong_span[0]) & (times - delay <= wrong_span[1])
        plan[inside] = wrong_span[2]
    a = math.exp(-2 * math.pi * bandwidth * dt)
    # white noise before the lag, scaled so the lag's output has the wanted sd
    gain = math.sqrt((1 + a) / (1 - a)) if a < 1 else 0.0
    sd = noise_rel * np.abs(plan) + model.steer_noise_floor_rad
    out = np.empty(n)
    y = plan[0]
    for k in range(n):
        y = a * y + (1 - a) * (plan[k] + (gain * sd[k] * noise[k] if k else 0.0))
        out[k] = y
    out = np.clip(np.round(out, 4), -STEER_WHEEL_LOCK_RAD, STEER_WHEEL_LOCK_RAD)

    windows = []
    for start, end, _level in held:
        spans = [(start, end)]
        if wrong_span is not None and start <= wrong_span[0] <= end:
            spans = [(start, wrong_span[0]), (wrong_span[1], end)]
        for s0, s1 in spans:
            s0, s1 = round(s0 + delay, 3), round(min(s1 + delay, duration_s), 3)
            if s1 > s0:
                windows.append((s0, s1))

    b.update({
        "reaction_delay_s": delay, "steer_bandwidth_hz": bandwidth, "steer_noise_rel": noise_rel,
        "request_amplitude_max_dev": max((abs(x - 1) for x in amps), default=0.0),
        "request_shift_max_s": max((abs(x) for x in shifts), default=0.0),
        "throttle_shift_s": throttle_shift, "pedal_stroke_s": stroke,
        "lift": lift_span is not None, "lift_level_pct": lift_level if lift_span else None,
        "lift_duration_s": lift_duration if lift_span else None,
        "wrong_way": wrong_span is not None,
        "wrong_way_fraction": wrong_fraction if wrong_span else None,
        "wrong_way_duration_s": wrong_duration if wrong_span else None,
        "floor_time_s": None if floor_time is None else floor_time + delay,
    })
    return SimulatedDriver(
        index=index, plant_seed=plant_seed, behaviour=b,
        steer_time_s=tuple(round(float(t), 3) for t in times),
        steer_wheel_rad=tuple(float(v) + 0.0 for v in out),
        throttle_time_s=tuple(round(t, 3) for t in pt),
        throttle_pct=tuple(round(float(p), 2) for p in pv),
        hold_windows_s=tuple(windows))


def _strictly_increasing(times, values):
    """Drop points that the moves made coincide or cross (rounded to 1 ms): the later
    value wins, as it would for a driver doing both at once."""
    out_t, out_v = [], []
    for t, v in zip(times, values, strict=True):
        t = round(t, 3)
        while out_t and t <= out_t[-1]:
            out_t.pop()
            out_v.pop()
        out_t.append(t)
        out_v.append(v)
    return out_t, out_v

