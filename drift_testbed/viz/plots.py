"""PNG figures (matplotlib, headless Agg backend).

Drift runs (drift_figures): time_history.png (paper Fig. 3) and two phase planes at the
instants the paper means, read from the run itself (no fixed times: the controller and
the tyres change):
- phase_plane_before_activation.png (Fig. 4a): the state of the last controller sample
  before the supervisor activated, with the driver's steering at that sample and the
  pedal the supervisor tested at activation (floored). That is the input the activation
  test compares against (lambda r_ss,max depends on the pedal through F_xr): the pedal is
  floored between those two samples, so the throttle applied during the last driver
  sample (still the approach throttle) is not the one the figure is about.
- phase_plane_hold.png (Fig. 4b): the middle of the first scored hold window (the
  driver's steady request, metrics hold_windows_s) once the controller has been active for
  the settling time, with the applied steering and throttle of that sample frozen.
The time history also shows what the task judged (drift_testbed.tasks): the verdict in
the title, the scored windows with their steadiness spreads, the initiation's yaw peak
and settling time, and the recovery from the centred wheel to the hand-back.
What each phase plane shows (instant, inputs, state, threshold, equilibria) is also
written to figures.json, so sentences about the figures can be checked after a re-run.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import AutoMinorLocator, MaxNLocator  # noqa: E402

from controller.phase_plane import phase_portrait  # noqa: E402
from controller.supervisor import Mode  # noqa: E402
from drift_testbed.controllers.api import MODE_CODES  # noqa: E402
from drift_testbed.outputs import write_json  # noqa: E402
from drift_testbed.tasks.metrics import authority, request_spans, scored_windows  # noqa: E402

DPI = 110
# Fixed margins (figure fractions) instead of fig.tight_layout(): tight_layout lays the
# ticks and labels out in a draw of its own, about a third of a run's figure time
# (0.3 of ~0.8 CPU s per figure, `drift-testbed bench`'s "figures"). These are the
# margins tight_layout chose on paper-drift's figures (single-track and MuJoCo), with a
# little room for wider tick labels; every label here is ours, of known length.
TIME_HISTORY_MARGINS = {"left": 0.075, "right": 0.853, "bottom": 0.048, "top": 0.949,
                        "hspace": 0.105}
# each further line of the time history's title (a failed verdict's reasons) lowers its
# top by this much (tight_layout: 0.949 for one line, 0.912 for three)
TIME_HISTORY_TITLE_LINE = 0.0185
CONVERGENCE_MARGINS = {"left": 0.105, "right": 0.806, "bottom": 0.052, "top": 0.957,
                       "hspace": 0.13}
# streamlines per axis ~ 30 x density, cost ~ density^2: 1.0 shows the flow's structure
# (every equilibrium's basin, the saddle's separatrices) for 0.6x the time of 1.3
STREAM_DENSITY = 1.0
ACTIVE_SHADE = {"color": "tab:green", "alpha": 0.12, "lw": 0}


def _style_axis(ax) -> None:
    ax.yaxis.set_major_locator(MaxNLocator(nbins=6, steps=[1, 2, 2.5, 5, 10]))
    ax.xaxis.set_minor_locator(AutoMinorLocator())
    ax.grid(True, which="major", alpha=0.35)
    ax.grid(True, which="minor", alpha=0.12)
    ax.tick_params(labelsize=9)


def _legend_right(ax, **kw) -> None:
    """Legend outside the axes, right of them: it covers no data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8,
              frameon=False, **kw)


def convergence_figure(runs, equilibrium: dict, path: Path, steering_ratio: float) -> None:
    """Fig. 2-like: V, beta, r, road-wheel delta, tau against time, all runs, eq dashed."""
    panels = [
        ("speed_mps", "V [m/s]", equilibrium["speed_mps"], 1.0),
        ("sideslip_rad", "beta [rad]", equilibrium["sideslip_rad"], 1.0),
        ("yaw_rate_radps", "r [rad/s]", equilibrium["yaw_rate_radps"], 1.0),
        ("applied_steer_rad", "delta (road wheel)\n[rad]", equilibrium["road_wheel_angle_rad"],
         steering_ratio),
        ("applied_throttle_pct", "tau [%]", equilibrium["throttle_pct"], 1.0),
    ]
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 11), sharex=True)
    for ax, (col, label, eq_value, scale) in zip(axes, panels, strict=True):
        for run in runs:
            t = run.recorder.column("time_s")
            ax.plot(t, scale * run.recorder.column(col), lw=1.2,
                    label=run.name + ("" if run.converged else " (not converged)"))
        ax.axhline(eq_value, color="k", ls="--", lw=1.0, label="drift equilibrium")
        ax.set_ylabel(label)
        _style_axis(ax)
    _legend_right(axes[0], title="initial state")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("NMPC on the single-track model: convergence to the drift equilibrium")
    fig.align_ylabels(axes)
    fig.subplots_adjust(**CONVERGENCE_MARGINS)
    _save(fig, path)


def _save(fig, path: Path) -> None:
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def shade_active(ax, t, active) -> None:
    active = np.asarray(active) > 0.5
    if not active.any():
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], active.astype(int), [0]])))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        ax.axvspan(t[start], t[min(stop, len(t)) - 1], **ACTIVE_SHADE)


EQ_STYLE = {"stable": ("o", "tab:green"), "saddle": ("o", "tab:red"),
            "unstable": ("X", "tab:purple")}


def frame_limits(points, margin: float = 0.15, min_span=(0.3, 0.3)):
    """((beta0, beta1), (r0, r1)) around the finite points (and the origin), with a margin."""
    p = np.array([q for q in points if np.all(np.isfinite(q))] + [[0.0, 0.0]], dtype=float)
    lo, hi = p.min(axis=0), p.max(axis=0)
    out = []
    for d in range(2):
        span = max(hi[d] - lo[d], min_span[d])
        mid = 0.5 * (hi[d] + lo[d])
        half = 0.5 * span * (1 + 2 * margin)
        out.append((float(mid - half), float(mid + half)))
    return tuple(out)


def phase_plane_axes(ax, portrait, state=None, trajectory=None, target=None) -> None:
    """Fig. 4-like: streamlines, equilibria by type, +/- lambda r_ss,max, current state
    (magenta square, as in the paper), the run's recent trajectory and the NMPC target."""
    speed = np.hypot(portrait.beta_dot, portrait.r_dot)
    logspeed = np.log10(speed + 1e-6)
    # grey, darker where the flow is fast; the lightest stays visible on white
    ax.streamplot(portrait.beta, portrait.r, portrait.beta_dot, portrait.r_dot,
                  color=logspeed, cmap="Greys", density=STREAM_DENSITY, linewidth=0.7,
                  arrowsize=0.8,
                  norm=matplotlib.colors.Normalize(logspeed.min() - 1.0, logspeed.max() + 0.5))
    ax.plot(portrait.beta, portrait.activation_line, color="tab:orange", lw=1.6,
            label="+/- lambda r_ss,max (activation)")
    ax.plot(portrait.beta, -portrait.activation_line, color="tab:orange", lw=1.6)
    if trajectory is not None and len(trajectory):
        tr = np.asarray(trajectory)
        ax.plot(tr[:, 0], tr[:, 1], color="tab:blue", lw=1.4, label="run's trajectory")
    for e in portrait.equilibria:
        marker, color = EQ_STYLE[e["kind"]]
        ax.plot(e["sideslip_rad"], e["yaw_rate_radps"], marker, color=color, ms=10,
                mec="k", mew=0.6, label=f"{e['kind']} equilibrium (model, inputs frozen)")
    if target is not None and all(math.isfinite(v) for v in target):
        ax.plot(*target, "*", color="gold", mec="k", ms=15,
                label="NMPC target (beta_ref, r_eq)")
    if state is not None:
        ax.plot(state[0], state[1], "s", color="magenta", mec="k", ms=10,
                label="current state", zorder=5)
    ax.axhline(0, color="k", lw=0.6, alpha=0.5)
    ax.axvline(0, color="k", lw=0.6, alpha=0.5)
    ax.set_xlim(portrait.beta[0], portrait.beta[-1])
    ax.set_ylim(portrait.r[0], portrait.r[-1])
    ax.set_xlabel("beta [rad]")
    ax.set_ylabel("r [rad/s]")
    ax.xaxis.set_major_locator(MaxNLocator(nbins=7))
    ax.yaxis.set_major_locator(MaxNLocator(nbins=7))
    ax.grid(True, alpha=0.25)
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    ax.legend(unique.values(), unique.keys(), fontsize=8, loc="upper center",
              bbox_to_anchor=(0.5, -0.13), ncol=2, frameon=False)


def phase_plane_margins(ax, title: str) -> dict:
    """The phase plane's margins: its legend sits below the axes in two columns, so the
    bottom margin grows by a row's height per two entries, and the top comes down by a
    line's height per line of the title above the axes' own (what tight_layout chose:
    bottom 0.182 for two rows, 0.206 for three, 0.229 for four; top 0.912 under one line,
    0.884 under two)."""
    legend = ax.get_legend()
    rows = math.ceil(len(legend.get_texts()) / 2) if legend is not None else 0
    lines = title.count("\n") + 1 if title else 0
    return {"left": 0.117, "right": 0.98, "bottom": 0.134 + 0.024 * rows,
            "top": 0.94 - 0.028 * lines}


def phase_plane_figure(path: Path, portrait, state=None, title: str = "", trajectory=None,
                       target=None) -> None:
    _save(phase_plane(portrait, state, title, trajectory, target), path)


def phase_plane(portrait, state=None, title: str = "", trajectory=None, target=None):
    """phase_plane_figure's figure, laid out, not saved."""
    fig, ax = plt.subplots(figsize=(7.5, 7.2))
    phase_plane_axes(ax, portrait, state, trajectory, target)
    ax.set_title(f"uncontrolled single-track model, V = {portrait.speed_mps:.1f} m/s, "
                 f"delta_w = {portrait.steer_wheel_rad:.2f} rad, "
                 f"tau = {portrait.throttle_pct:.0f} %", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(**phase_plane_margins(ax, title))
    return fig


def time_history_figure(path: Path, rec, title: str, marks=(), metrics=None) -> None:
    """Fig. 3-like: V/V_ref, beta/beta_ref, r, steering and throttle; active shaded.
    marks: (time, label) drawn as vertical lines in every panel (the phase-plane
    instants); metrics: a drift run's metrics.json, whose verdict, scored windows,
    initiation and recovery are drawn (draw_judged)."""
    _save(time_history(rec, title, marks, metrics), path)


def time_history(rec, title: str, marks=(), metrics=None):
    """time_history_figure's figure, laid out, not saved."""
    t = rec.column("time_s")
    active = rec.column("active")
    fig, axes = plt.subplots(5, 1, figsize=(11, 12), sharex=True)
    spec = [  # (column, label, colour, style) per line; "V [m/s]" the axis label
        ([("speed_mps", "V", "k", "-"), ("speed_ref_mps", "V_ref", "tab:orange", "-")],
         "V [m/s]"),
        ([("sideslip_rad", "beta", "k", "-"), ("sideslip_ref_rad", "beta_ref", "tab:orange", "-")],
         "beta [rad]"),
        ([("yaw_rate_radps", "r", "k", "-"),
          ("yaw_rate_eq_radps", "r_eq (drift\nequilibrium)", "tab:orange", "--"),
          ("yaw_rate_activation_radps", "lambda r_ss,max\n(activation)", "tab:purple", "-")],
         "r [rad/s]"),
        ([("driver_steer_rad", "driver delta_d", "tab:blue", "-"),
          ("applied_steer_rad", "applied delta_w", "tab:orange", "-")], "steering wheel [rad]"),
        ([("driver_throttle_pct", "driver tau_d", "tab:blue", "-"),
          ("applied_throttle_pct", "applied tau", "tab:orange", "-")], "throttle [%]"),
    ]
    for ax, (lines, ylabel) in zip(axes, spec, strict=True):
        shade_active(ax, t, active)
        for col, label, color, style in lines:
            if col in rec.columns:  # controllers log different columns
                ax.plot(t, rec.column(col), lw=1.2, color=color, ls=style, label=label)
        for tm, label in marks:
            ax.axvline(tm, color="0.35", ls=":", lw=1.2)
            if ax is axes[0]:
                ax.annotate(label, (tm, 1.0), xycoords=("data", "axes fraction"),
                            xytext=(2, 2), textcoords="offset points", fontsize=8,
                            color="0.25", va="bottom")
        ax.set_ylabel(ylabel)
        _style_axis(ax)
        _legend_right(ax)
    xlabel = "time [s]   (green: the controller has authority"
    if metrics is not None:
        title = draw_judged(axes, rec, metrics, title)
        xlabel += "; grey: the scored hold windows"
    axes[-1].set_xlabel(xlabel + ")")
    if len(t) > 1 and t[-1] > t[0]:
        axes[-1].set_xlim(t[0], t[-1])
    fig.suptitle(title)
    fig.align_ylabels(axes)
    fig.subplots_adjust(**{**TIME_HISTORY_MARGINS, "top": TIME_HISTORY_MARGINS["top"]
                           - TIME_HISTORY_TITLE_LINE * title.count("\n")})
    return fig


JUDGED_SHADE = {"color": "0.5", "alpha": 0.13, "lw": 0}
FAIL_COLOR, PASS_COLOR = "tab:red", "0.2"


def draw_judged(axes, rec, metrics: dict, title: str) -> str:
    """What the drift task judged, on the time history's five panels (V, beta, r, wheel,
    throttle): each scored window shaded, with its 5-95 % wheel and throttle spreads (red
    where over the threshold); the initiation's yaw-rate peak and settling time; the
    recovery from the centred wheel to the hand-back. Returns the title with the verdict."""
    verdict = metrics.get("verdict") or {}
    limits = {c["name"]: c for c in verdict.get("criteria", [])}
    _v_ax, beta_ax, r_ax, steer_ax, thr_ax = axes

    def colour(name):
        c = limits.get(name)
        return FAIL_COLOR if c is not None and not c["passed"] else PASS_COLOR

    for w in (metrics.get("steadiness") or {}).get("windows", []):
        lo, hi = w["start_s"], w["end_s"]
        for ax in axes:
            ax.axvspan(lo, hi, **JUDGED_SHADE)
        mid = 0.5 * (lo + hi)
        for ax, key, fmt, name in (
                (steer_ax, "steer_spread_rad", "{:.1f} rad", "steer_spread_rad"),
                (thr_ax, "throttle_spread_pct", "{:.0f} %", "throttle_spread_pct")):
            if w.get(key) is None:
                continue
            limit = limits.get(name, {}).get("threshold")
            red = limit is not None and w[key] > limit
            ax.annotate(f"spread {fmt.format(w[key])}", (mid, 0.97),
                        xycoords=("data", "axes fraction"), ha="center", va="top",
                        fontsize=7, color=FAIL_COLOR if red else PASS_COLOR)
    init = metrics.get("initiation") or {}
    t = rec.column("time_s")
    if init.get("yaw_rate_peak_radps") is not None and init.get("start_s") is not None:
        r = np.abs(rec.column("yaw_rate_radps"))
        lo = init["start_s"]
        first = (metrics.get("hold_windows_s") or [[lo, lo]])[0][0]
        sel = np.flatnonzero((t >= lo) & (t <= max(first, lo)))
        if sel.size:
            k = sel[np.argmax(r[sel])]
            y = rec.column("yaw_rate_radps")[k]
            r_ax.plot(t[k], y, "v", color=colour("yaw_rate_overshoot_ratio"), ms=6)
            ratio = init.get("yaw_rate_overshoot_ratio")
            if ratio is not None:
                r_ax.annotate(f"{ratio:.2f} x steady", (t[k], y), xytext=(6, 0),
                              textcoords="offset points", fontsize=7, va="center",
                              color=colour("yaw_rate_overshoot_ratio"))
    if init.get("settling_time_s") is not None:
        ts = init["start_s"] + init["settling_time_s"]
        beta_ax.axvline(ts, color=colour("settling_time_s"), ls="--", lw=0.8)
        beta_ax.annotate(f"settled {init['settling_time_s']:.1f} s", (ts, 0.03),
                         xycoords=("data", "axes fraction"), xytext=(3, 0),
                         textcoords="offset points", fontsize=7,
                         color=colour("settling_time_s"))
    rec_m = metrics.get("recovery") or {}
    if rec_m.get("wheel_centred_at_s") is not None and rec_m.get("handed_back_at_s") is not None:
        a, b = rec_m["wheel_centred_at_s"], rec_m["handed_back_at_s"]
        steer_ax.annotate("", (b, 0.08), (a, 0.08), xycoords=("data", "axes fraction"),
                          arrowprops={"arrowstyle": "->", "color": colour("recovery_time_s")})
        steer_ax.annotate(f"recovery {rec_m['recovery_time_s']:.1f} s", (b, 0.08),
                          xycoords=("data", "axes fraction"), xytext=(3, 0),
                          textcoords="offset points", fontsize=7, va="center",
                          color=colour("recovery_time_s"))
    if not verdict:
        return title
    head = f"{verdict['task']}: " + ("pass" if verdict["passed"] else "FAIL")
    failed = [c["text"] for c in verdict.get("criteria", []) if not c["passed"]]
    if failed:
        lines, line = [], ""
        for part in failed:  # wrap the reasons, the title stays inside the figure
            if line and len(line) + len(part) > 110:
                lines.append(line)
                line = ""
            line = f"{line}; {part}" if line else part
        lines.append(line)
        head += "\n" + "\n".join(lines)
    return f"{title}  ({head})" if not failed else f"{title}\n{head}"


# --- the phase-plane instants of a drift run --------------------------------------------------

def activation_index(rec) -> int | None:
    """First sample in mode active (the `mode` column, else `active`), or None."""
    on = np.flatnonzero(authority(rec)[0])
    return int(on[0]) if on.size else None


def phase_plane_instants(rec, scenario) -> list[dict]:
    """The instants of Fig. 4a and 4b in this run: [{figure, file, index, time_s, steer,
    throttle, why}] (4a absent if the controller never activated, 4b if it never held)."""
    t = rec.column("time_s")
    out = []
    i_act = activation_index(rec)
    if i_act is not None and i_act > 0:
        i = i_act - 1
        out.append({
            "figure": "4a", "file": "phase_plane_before_activation.png", "index": i,
            "time_s": float(t[i]), "steer": float(rec.column("driver_steer_rad")[i]),
            "throttle": float(rec.column("driver_throttle_pct")[i_act]),
            "why": (f"last sample before activation at {t[i_act]:.2f} s; driver's steering, "
                    f"pedal as tested at activation (floored)")})
    if i_act is not None:
        # active or handing back: the controller holds any authority (the mode column's
        # codes above the driver's, else the `active` flag)
        mode = rec.column("mode") if "mode" in rec.columns else rec.column("active")
        on = np.flatnonzero(mode > MODE_CODES[Mode.DRIVER])
        t_on, t_off = float(t[on[0]]), float(t[on[-1]])
        sup = scenario.supervisor
        spans = request_spans(scenario.driver, sup.deactivation_steer_tol_rad,
                              sup.full_throttle_pct, t_off)
        # the drift as the controller holds it: the request while it is active, settled
        windows = scored_windows([(max(a, t_on), min(b, t_off)) for a, b in spans], t_off)
        if windows:
            tm = 0.5 * (windows[0][0] + windows[0][1])
            i = int(np.argmin(np.abs(t - tm)))
            out.append({
                "figure": "4b", "file": "phase_plane_hold.png", "index": i,
                "time_s": float(t[i]), "steer": float(rec.column("applied_steer_rad")[i]),
                "throttle": float(rec.column("applied_throttle_pct")[i]),
                "why": (f"middle of the first hold window {windows[0][0]:g}-{windows[0][1]:g} s;"
                        " applied steering and throttle frozen")})
    return out


def _column(rec, name, i):
    return float(rec.column(name)[i]) if name in rec.columns else math.nan


def phase_plane_at_instant(rec, instant: dict, vehicle, activation_lambda: float,
                           history_s: float = 3.0):
    """(portrait framed on the data, state, trajectory, target, facts) at an instant."""
    i = instant["index"]
    t = rec.column("time_s")
    beta, r = rec.column("sideslip_rad"), rec.column("yaw_rate_radps")
    speed = max(float(rec.column("speed_mps")[i]), 1.0)
    state = (float(beta[i]), float(r[i]))
    k0 = int(np.searchsorted(t, t[i] - history_s))
    trajectory = np.column_stack([beta[k0:i + 1], r[k0:i + 1]])
    target = (_column(rec, "sideslip_ref_rad", i), _column(rec, "yaw_rate_eq_radps", i))
    args = (vehicle, speed, instant["steer"], instant["throttle"], activation_lambda)
    wide = phase_portrait(*args)  # default ranges: every equilibrium the figure should show
    points = [state, *trajectory, target] + [
        (e["sideslip_rad"], e["yaw_rate_radps"]) for e in wide.equilibria]
    (b0, b1), (r0, r1) = frame_limits(points)
    portrait = phase_portrait(*args, beta_range=(b0, b1), r_range=(r0, r1), n=41,
                              equilibria=False)  # the wide portrait's, filtered below
    portrait.equilibria = [e for e in wide.equilibria
                           if b0 <= e["sideslip_rad"] <= b1 and r0 <= e["yaw_rate_radps"] <= r1]
    threshold = float(np.interp(state[0], portrait.beta, portrait.activation_line))
    facts = {**{k: v for k, v in instant.items() if k != "index"}, "speed_mps": speed,
             "sideslip_rad": state[0], "yaw_rate_radps": state[1],
             "activation_threshold_radps": threshold,
             "target": list(target),
             "equilibria": [{k: e[k] for k in ("sideslip_rad", "yaw_rate_radps", "kind")}
                            for e in portrait.equilibria]}
    return portrait, state, trajectory, target, facts


def drift_figures(out: Path, scenario, rec, metrics: dict) -> list[Path]:
    """time_history.png (with what the task judged) and the phase planes; figures.json says
    what the phase planes show."""
    instants = phase_plane_instants(rec, scenario)
    paths = [out / "time_history.png"]
    time_history_figure(paths[0], rec, f"{scenario.name} on {metrics['plant']}",
                        marks=[(p["time_s"], f"Fig. 4{p['figure'][-1]}") for p in instants],
                        metrics=metrics)
    facts = []
    for instant in instants:
        portrait, state, trajectory, target, fact = phase_plane_at_instant(
            rec, instant, scenario.vehicle, scenario.supervisor.activation_lambda)
        p = out / instant["file"]
        title = (f"{scenario.name}, t = {instant['time_s']:.2f} s (paper Fig. {instant['figure']}):"
                 f"\n{instant['why']}")
        phase_plane_figure(p, portrait, state, title, trajectory,
                           target if instant["figure"] == "4b" else None)
        paths.append(p)
        facts.append(fact)
    write_json(out / "figures.json", {"phase_planes": facts})
    return paths
