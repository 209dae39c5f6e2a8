"""A sweep's figures: success map, error distributions, hold error per parameter."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from drift_testbed.viz import pyplot


def _attribution_line(rows: list[dict]) -> str:
    """'' without --oracle, else the failure classes (drift_testbed.sweep.oracle)."""
    if not any(r.get("failure_class") for r in rows):
        return ""
    count = {c: sum(r.get("failure_class") == c for r in rows)
             for c in ("mismatch", "structural", "unattributed")}
    return (f"\nfailures: {count['mismatch']} model mismatch (oracle passes), "
            f"{count['structural']} structural, {count['unattributed']} unattributed")


def sweep_figures(out: Path, rows: list[dict], param_names: list[str], task) -> list[Path]:
    """success_map.png (first two varied parameters), errors.png (distributions) and,
    with several parameters, parameters.png (hold error against each); task: the
    scenario's Task, whose hold threshold is drawn."""
    plt = pyplot()

    written = []
    ok = np.array([bool(r["success"]) for r in rows])
    hold = np.array([np.nan if r["hold_sideslip_rms_error_rad"] is None
                     else r["hold_sideslip_rms_error_rad"] for r in rows], dtype=float)
    names = [n for n in param_names
             if all(isinstance(r.get(n), int | float) for r in rows)]
    thr = task.thresholds.hold_sideslip_rms_max_rad
    if names:
        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        x = np.array([r[names[0]] for r in rows], dtype=float)
        y = (np.array([r[names[1]] for r in rows], dtype=float) if len(names) > 1 else hold)
        sc = ax.scatter(x[ok], y[ok], c=np.nan_to_num(hold[ok], nan=1.0), cmap="viridis",
                        vmin=0, vmax=2 * thr, marker="o", s=80, edgecolors="k",
                        label="success")
        ax.scatter(x[~ok], y[~ok], c=np.nan_to_num(hold[~ok], nan=2 * thr), cmap="viridis",
                   vmin=0, vmax=2 * thr, marker="X", s=110, edgecolors="r", linewidths=1.2,
                   label="failure")
        fig.colorbar(sc, ax=ax, label="hold sideslip RMS error [rad]")
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1] if len(names) > 1 else "hold sideslip RMS error [rad]")
        if len(names) == 1:
            ax.axhline(thr, color="r", ls="--", lw=1)
        ax.set_title(f"{task.id}: success {ok.sum()}/{ok.size} (o success, x failure)"
                     + _attribution_line(rows), fontsize=9)
        ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "success_map.png", dpi=110)
        plt.close(fig)
        written.append(out / "success_map.png")
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    speed = np.array([np.nan if r["speed_rms_error_mps"] is None else r["speed_rms_error_mps"]
                      for r in rows], dtype=float)
    for ax, data, label, line in ((axes[0], hold, "hold sideslip RMS error [rad]", thr),
                                  (axes[1], speed, "speed RMS error (active) [m/s]", None)):
        finite = data[np.isfinite(data)]
        bins = max(5, min(30, finite.size // 2)) if finite.size else 5
        if line is not None and finite.size:
            # bin edges on the threshold divided by a power of two (so no bar straddles
            # it), fine enough for ~10 bars when every error is far below it, at most ~40
            width = line / 2 * max(1, math.ceil(finite.max() / (line / 2) / 40))
            while width > line / 64 and finite.max() / width < 10:
                width /= 2
            bins = np.arange(0.0, finite.max() + width, width)
        ax.hist([data[ok & np.isfinite(data)], data[~ok & np.isfinite(data)]], bins=bins,
                stacked=True, color=["tab:green", "tab:red"], label=["success", "failure"])
        if line is not None:
            ax.axvline(line, color="k", ls="--", lw=1, label="success threshold")
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "errors.png", dpi=110)
    plt.close(fig)
    written.append(out / "errors.png")
    if len(names) > 2:
        cols = 4
        nrows = math.ceil(len(names) / cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(3.2 * cols, 2.6 * nrows), squeeze=False)
        for ax, name in zip(axes.flat, names, strict=False):
            x = np.array([r[name] for r in rows], dtype=float)
            ax.scatter(x[ok], hold[ok], s=12, c="tab:green")
            ax.scatter(x[~ok], np.nan_to_num(hold[~ok], nan=2 * thr), s=14, c="tab:red",
                       marker="x")
            ax.axhline(thr, color="k", ls="--", lw=0.8)
            ax.set_xlabel(name, fontsize=8)
            ax.tick_params(labelsize=7)
        for ax in list(axes.flat)[len(names):]:
            ax.set_visible(False)
        axes[0, 0].set_ylabel("hold beta RMS [rad]", fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "parameters.png", dpi=100)
        plt.close(fig)
        written.append(out / "parameters.png")
    return written
