"""PNG figures (matplotlib, headless Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def convergence_figure(runs, equilibrium: dict, path: Path, steering_ratio: float) -> None:
    """Fig. 2-like: V, beta, r, road-wheel delta, tau against time, all runs, eq dashed."""
    panels = [
        ("speed_mps", "V [m/s]", equilibrium["speed_mps"], 1.0),
        ("sideslip_rad", "beta [rad]", equilibrium["sideslip_rad"], 1.0),
        ("yaw_rate_radps", "r [rad/s]", equilibrium["yaw_rate_radps"], 1.0),
        ("applied_steer_rad", "delta (road wheel) [rad]", equilibrium["road_wheel_angle_rad"],
         steering_ratio),
        ("applied_throttle_pct", "tau [%]", equilibrium["throttle_pct"], 1.0),
    ]
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 11), sharex=True)
    for ax, (col, label, eq_value, scale) in zip(axes, panels, strict=True):
        for run in runs:
            t = run.recorder.column("time_s")
            ax.plot(t, scale * run.recorder.column(col), lw=1.2,
                    label=run.name + ("" if run.converged else " (not converged)"))
        ax.axhline(eq_value, color="k", ls="--", lw=1.0, label="equilibrium")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2, loc="best")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("NMPC on the single-track model: convergence to the drift equilibrium")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def shade_active(ax, t, active) -> None:
    active = np.asarray(active) > 0.5
    if not active.any():
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], active.astype(int), [0]])))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        ax.axvspan(t[start], t[min(stop, len(t)) - 1], color="tab:green", alpha=0.12, lw=0)
