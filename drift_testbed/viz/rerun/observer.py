"""RerunObserver: logs a closed-loop run (drift_testbed.sim.loop) to a recording.

The default blueprint is sent from on_start, when the plant (its wheels) is known.
Cost: a Python rr.log call costs 30-100 us here, more than a controller sample
can spare, so per-sample values are buffered and sent with rr.send_columns every
`flush_every` samples, and the 3D scene (body poses, arrows, NMPC path, wheel
slips, phase-plane point) is sampled every `scene_every`-th controller sample.
The entity layout is documented in docs/rerun.md.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from controller.errors import ConfigError
from drift_testbed.sim.observer import RunObserver
from drift_testbed.tasks.api import verdict_line, verdict_markdown, verdict_of
from drift_testbed.viz.rerun.blueprint import blueprint
from drift_testbed.viz.rerun.cameras import camera_poses
from drift_testbed.viz.rerun.common import (
    ARROW_LIFT_M,
    BODY_AXIS_M,
    CHASE_CAMERA,
    CHASE_FOV_Y_RAD,
    CORNER_COLORS,
    DEFAULT_FLUSH_EVERY,
    DEFAULT_SCENE_EVERY,
    EVENT_LIST,
    FILE_FLUSH_EVERY,
    MODE_COLORS_2D,
    MODE_COLORS_3D,
    PLAN_RADIUS,
    SERIES,
    SERIES_KEYS,
    SLIP_SERIES,
    THRESHOLD,
    TIMELINE,
    TOP_CAMERA,
    TOP_FOV_Y_RAD,
    TRAIL_CHUNK_S,
    TRAIL_RADIUS,
    TRAIL_Z_M,
    VELOCITY_ARROW_S,
    VERDICT,
    WHEEL_TOP_LIFT_M,
    import_rerun,
    to_float,
    xyzw,
)
from drift_testbed.viz.rerun.geometry import CarGeometry, log_ground_grid
from drift_testbed.viz.rerun.phase import LABEL_COLOR, PhaseGrid
from drift_testbed.viz.rerun.sinks import compact_recording, open_recording
from drift_testbed.viz.rerun.trail import GrowingTrail

WHEEL_TOPS = "world/car_top/tyres"
BOX_CAR_ROOF_M = 0.85
VELOCITY_COLOR = (60, 230, 120)
HEADING_COLOR = (245, 245, 245)
PLAN_COLOR = (235, 60, 235)
CURVE_EVERY = 5  # scene frames between activation-threshold curves (5 Hz)
TARGET_COLOR = (20, 170, 60)
EVENT_LIST_MAX = 30


def _guarded(method):
    """Logging must never end a run: the first error is reported once, logging stops."""

    def wrapper(self, *args, **kwargs):
        if self.failed is not None:
            return None
        try:
            return method(self, *args, **kwargs)
        except Exception as exc:
            self.failed = f"{type(exc).__name__}: {exc}"
            print(f"rerun: logging stopped after an error: {self.failed}", file=sys.stderr)
            try:
                self.rec.disconnect()
            except Exception:  # the stream may already be broken; the run goes on
                pass
            return None

    wrapper.__name__ = method.__name__
    wrapper.__doc__ = method.__doc__
    return wrapper


class RerunObserver(RunObserver):
    """Logs a closed-loop run to a rerun RecordingStream (see docs/rerun.md).

    compact: after the stream is closed, rewrite the file with `rerun rrd optimize`
    (record_path must be given; sinks.compact_recording).
    """

    def __init__(self, recording, scene_every: int = DEFAULT_SCENE_EVERY,
                 flush_every: int = DEFAULT_FLUSH_EVERY, slips: bool = True,
                 trail_chunk_s: float = TRAIL_CHUNK_S, close: bool = True,
                 record_path=None, compact: bool = True):
        if int(scene_every) < 1 or int(flush_every) < 1:
            raise ConfigError("RerunObserver: scene_every and flush_every must be >= 1")
        self.rr = import_rerun()
        self.rec = recording
        self.scene_every = int(scene_every)
        self.flush_every = int(flush_every)
        self.slips = slips
        self.close = close
        self.record_path = record_path
        self.compact = compact
        self.compaction: dict | None = None
        self.failed: str | None = None
        self.samples = 0
        self.scene_frames = 0
        self._trail = GrowingTrail("world/cog_trail", trail_chunk_s, 3, MODE_COLORS_3D,
                                   TRAIL_RADIUS)
        self._phase_trail = GrowingTrail("phase_plane/beta_r/trajectory", trail_chunk_s, 2,
                                         MODE_COLORS_2D, TRAIL_RADIUS)
        self._grid = PhaseGrid()
        self._event_lines: list[str] = []
        self._geometry: CarGeometry | None = None
        self._scratch = None
        self._wheel_names: tuple[str, ...] = ()
        self._roof_m = BOX_CAR_ROOF_M
        self._ended = False
        self._reset_buffers()

    # --- buffers -----------------------------------------------------------------------------
    def _reset_buffers(self) -> None:
        self._t: list[float] = []
        self._vals: list[list[float]] = []
        self._scene_t: list[float] = []
        self._poses: list[tuple[np.ndarray, np.ndarray]] = []
        self._tops: list[tuple[np.ndarray, np.ndarray]] = []
        self._cameras: list[tuple] = []
        self._arrows: list[tuple[list, list, list]] = []
        self._plans: list[np.ndarray | None] = []
        self._phase: list[tuple[list, list]] = []
        self._curves: list[tuple[float, list]] = []
        self._grids: list[tuple[float, tuple, tuple]] = []
        self._slip_vals: list[np.ndarray] = []

    # --- RunObserver hooks -------------------------------------------------------------------
    @_guarded
    def on_start(self, info, plant) -> None:
        rr, rec = self.rr, self.rec
        if info is not None and info.name:
            rec.send_recording_name(str(info.name))
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for s in SERIES:
            if s.sparse:
                rec.log(s.path, rr.SeriesPoints(names=s.name, colors=[s.color],
                                                markers="cross", marker_sizes=6.0), static=True)
            else:
                rec.log(s.path, rr.SeriesLines(names=s.name, colors=[s.color], widths=1.5),
                        static=True)
        caps = plant.capabilities
        if caps.mjcf_geometry:
            import mujoco  # only MJCF plants need it (CarGeometry says why it is here)

            self._geometry = CarGeometry(plant.mj_model)
            self._geometry.log_static(rec, rr)
            log_ground_grid(rec, rr, plane="world/ground" not in self._geometry.static_paths)
            self._geometry.log_wheel_tops(rec, rr, WHEEL_TOPS)
            self._scratch = mujoco.MjData(plant.mj_model)
            self._roof_m = self._geometry.roof_m
        else:
            # plants without MJCF geometry (single-track): a box of the car's size, on a ground
            log_ground_grid(rec, rr, plane=True)
            rec.log("world/car/chassis/body", rr.Boxes3D(
                half_sizes=[[2.35, 0.9, 0.35]], centers=[[0, 0, 0.5]],
                colors=[(190, 25, 25)], fill_mode=rr.components.FillMode.Solid), static=True)
            rec.log(WHEEL_TOPS, rr.Boxes3D(
                half_sizes=[[0.33, 0.11, 0.02]] * 4, colors=[(20, 20, 20)] * 4,
                fill_mode=rr.components.FillMode.Solid), static=True)
        for path, fov in ((CHASE_CAMERA, CHASE_FOV_Y_RAD), (TOP_CAMERA, TOP_FOV_Y_RAD)):
            # invisible frustum (transparent, zero width, tiny image plane): a view that
            # looks through a camera would otherwise draw its image plane's frame
            rec.log(path, rr.Pinhole(fov_y=fov, aspect_ratio=1.6,
                                     camera_xyz=rr.ViewCoordinates.RDF,
                                     image_plane_distance=0.001, color=(0, 0, 0, 0),
                                     line_width=0.0), static=True)
        if self.slips and caps.wheel_data:
            self._wheel_names = tuple(plant.wheel_data().names)
            colors = CORNER_COLORS * (len(self._wheel_names) // len(CORNER_COLORS) + 1)
            for group, _field, unit in SLIP_SERIES:
                for wheel, color in zip(self._wheel_names, colors, strict=False):
                    rec.log(f"{group}/{wheel}",
                            rr.SeriesLines(names=f"{wheel} [{unit}]", colors=[color]),
                            static=True)
        rec.send_blueprint(blueprint(self._wheel_names), make_active=False, make_default=True)
        # the first line of the event log and list: what runs (every view then has data)
        what = " on ".join(x for x in (getattr(info, "name", ""), getattr(info, "plant", ""))
                           if x)
        self._log_event(0.0, f"run started: {what or 'closed loop'}", "info")

    @_guarded
    def on_step(self, row: dict, plant, control) -> None:
        t = float(row["time_s"])
        self._t.append(t)
        # np.array(..., dtype=float) at the flush turns None into NaN: no per-value work here
        self._vals.append([row.get(key) for key in SERIES_KEYS])
        if self.samples % self.scene_every == 0:
            self._scene(t, row, plant, control.plan, control.plan_times_s, control.mode)
        self.samples += 1
        if len(self._t) >= self.flush_every:
            self._flush()

    @_guarded
    def on_event(self, event) -> None:
        self._log_event(float(event.time_s), event.text, event.level.value)

    def _log_event(self, time_s: float, text: str, level: str) -> None:
        rr = self.rr
        levels = {"warn": rr.TextLogLevel.WARN, "error": rr.TextLogLevel.ERROR}
        self.rec.set_time(TIMELINE, duration=time_s)
        self.rec.log("events", rr.TextLog(text, level=levels.get(level, rr.TextLogLevel.INFO)))
        # the same as a document that wraps its lines (a text log cuts long bodies off)
        mark = {"warn": "**warning** ", "error": "**error** "}.get(level, "")
        self._event_lines.append(f"- {time_s:.2f} s: {mark}{_md(text)}")
        lines = self._event_lines[-EVENT_LIST_MAX:]
        skipped = len(self._event_lines) - len(lines)
        head = [f"({skipped} earlier events in the log tab)"] if skipped else []
        self.rec.log(EVENT_LIST, rr.TextDocument("\n".join(head + lines),
                                                 media_type=rr.MediaType.MARKDOWN))

    @_guarded
    def on_result(self, metrics: dict) -> None:
        """The verdict: a line in the events at the run's last sample, and its table in the
        "verdict" document (static: it reads the same wherever the time cursor is)."""
        verdict = verdict_of(metrics)
        if verdict is None:
            return
        end = float(metrics.get("sim_duration_s") or 0.0)
        self._log_event(end, verdict_line(verdict), "info" if verdict["passed"] else "warn")
        self.rec.log(VERDICT, self.rr.TextDocument(verdict_markdown(verdict),
                                                   media_type=self.rr.MediaType.MARKDOWN),
                     static=True)

    @_guarded
    def on_end(self) -> None:
        if self._ended:
            return
        self._ended = True
        self._flush()
        if self.close:
            self.rec.flush()
            # disconnect writes the file footer and closes it, so the .rrd is complete
            self.rec.disconnect()
            if self.compact and self.record_path is not None:
                self.compaction = compact_recording(self.record_path)

    # --- sampling ----------------------------------------------------------------------------
    def _scene(self, t, row, plant, plan, plan_times, mode) -> None:
        x, y = to_float(row.get("x_m")), to_float(row.get("y_m"))
        psi = to_float(row.get("heading_rad"))
        v, beta = to_float(row.get("speed_mps")), to_float(row.get("sideslip_rad"))
        z = 0.5
        if self._wheel_names:
            w = plant.wheel_data()
            self._slip_vals.append(np.concatenate(
                [w.slip_ratio, w.slip_angle_rad, w.normal_load_n]))
        if self._geometry is not None:
            d = self._scratch
            d.qpos[:] = plant.qpos()
            self._geometry._mujoco.mj_kinematics(self._geometry.model, d)
            ids = [b for b, _p in self._geometry.bodies]
            self._poses.append((np.array(d.xpos[ids]), xyzw(d.xquat[ids])))
            self._tops.append(self._geometry.wheel_tops(d))
            z = float(d.xpos[self._geometry.root][2])
        else:
            q = [0.0, 0.0, math.sin(psi / 2), math.cos(psi / 2)]
            self._poses.append((np.array([[x, y, 0.0]]), np.array([q])))
            self._tops.append(_box_car_tyres(x, y, psi,
                                             to_float(row.get("road_wheel_angle_rad"))))
            z = 0.0
        self._scene_t.append(t)
        if math.isfinite(x) and math.isfinite(y):
            self._trail.add(t, [x, y, TRAIL_Z_M], mode)
        if not math.isfinite(psi):
            psi = 0.0
        course = psi + (beta if math.isfinite(beta) and v > 1.0 else 0.0)
        self._cameras.append(camera_poses(x if math.isfinite(x) else 0.0,
                                          y if math.isfinite(y) else 0.0, course))
        za = z + self._roof_m + ARROW_LIFT_M
        self._arrows.append((
            [x, y, za],
            [VELOCITY_ARROW_S * v * math.cos(course), VELOCITY_ARROW_S * v * math.sin(course),
             0.0],
            [BODY_AXIS_M * math.cos(psi), BODY_AXIS_M * math.sin(psi), 0.0],
        ))
        self._plans.append(None if plan is None else
                           self._predicted_path(plan, plan_times, x, y, psi))
        r = to_float(row.get("yaw_rate_radps"))
        eq = [to_float(row.get("sideslip_ref_rad")), to_float(row.get("yaw_rate_eq_radps"))]
        self._phase.append(([beta, r], eq))
        grown = self._grid.update([beta, r])
        if all(math.isfinite(c) for c in eq):
            grown = self._grid.update(eq) or grown
        if grown:
            self._grids.append((t, self._grid.transform(), *self._grid.lines(),
                                *self._grid.labels()))
        if grown or (self.scene_frames + len(self._scene_t) - 1) % CURVE_EVERY == 0:
            self._curves.append((t, self._grid.activation_curves(
                beta, to_float(row.get("yaw_rate_activation_radps")))))
        if math.isfinite(beta) and math.isfinite(r):
            self._phase_trail.add(t, [beta, r], mode)

    @staticmethod
    def _predicted_path(plan, plan_times, x, y, psi) -> np.ndarray:
        p = np.asarray(plan, dtype=float)
        times = (np.arange(len(p)) * 0.01 if plan_times is None
                 else np.asarray(plan_times, dtype=float))
        dt = np.diff(times)
        v, beta, r = p[:, 0], p[:, 1], p[:, 2]
        # forward Euler over the horizon from the current pose, as the NMPC's
        # states are only (V, beta, r): heading and position follow from them
        heading = psi + np.concatenate([[0.0], np.cumsum(r[:-1] * dt)])
        course = heading + beta
        px = x + np.concatenate([[0.0], np.cumsum(v[:-1] * np.cos(course[:-1]) * dt)])
        py = y + np.concatenate([[0.0], np.cumsum(v[:-1] * np.sin(course[:-1]) * dt)])
        return np.column_stack([px, py, np.full_like(px, TRAIL_Z_M + 0.02)]).astype(np.float32)

    # --- sending -----------------------------------------------------------------------------
    def _flush(self) -> None:
        rr, rec = self.rr, self.rec
        if self._t:
            times = np.array(self._t)
            vals = np.array(self._vals, dtype=float)
            for j, s in enumerate(SERIES):
                col = s.values(vals[:, j])
                t = times
                if s.sparse:
                    keep = np.isfinite(col) & (col != 0)
                    if not keep.any():
                        continue
                    t, col = times[keep], col[keep]
                rec.send_columns(s.path, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                                 columns=rr.Scalars.columns(scalars=col))
        if self._scene_t:
            self._send_scene()
        self._trail.send(rec, rr, rr.LineStrips3D)
        self._phase_trail.send(rec, rr, rr.LineStrips2D)
        self._reset_buffers()

    def _send_scene(self) -> None:
        rr, rec = self.rr, self.rec
        times = rr.TimeColumn(TIMELINE, duration=np.array(self._scene_t))
        n = len(self._scene_t)
        self.scene_frames += n
        pos = np.array([p[0] for p in self._poses])  # (frames, bodies, 3)
        quat = np.array([p[1] for p in self._poses])
        paths = ([p for _b, p in self._geometry.bodies] if self._geometry is not None
                 else ["world/car/chassis"])
        for k, path in enumerate(paths):
            rec.send_columns(path, indexes=[times], columns=rr.Transform3D.columns(
                translation=pos[:, k], quaternion=quat[:, k]))
        tops = [c for c, _q in self._tops]
        if tops and len(tops[0]):
            rec.send_columns(WHEEL_TOPS, indexes=[times], columns=rr.Boxes3D.columns(
                centers=np.concatenate(tops), quaternions=np.concatenate(
                    [q for _c, q in self._tops])).partition([len(c) for c in tops]))
        for k, path in enumerate((CHASE_CAMERA, TOP_CAMERA)):
            rec.send_columns(path, indexes=[times], columns=rr.Transform3D.columns(
                translation=np.array([c[k][0] for c in self._cameras]),
                quaternion=np.array([c[k][1] for c in self._cameras])))
        origins = np.array([a[0] for a in self._arrows])
        rec.send_columns("world/car_state/velocity", indexes=[times], columns=rr.Arrows3D.columns(
            origins=origins, vectors=np.array([a[1] for a in self._arrows]),
            colors=[VELOCITY_COLOR] * n, radii=[0.07] * n))
        rec.send_columns("world/car_state/heading", indexes=[times],
                         columns=rr.Arrows3D.columns(
                             origins=origins, vectors=np.array([a[2] for a in self._arrows]),
                             colors=[HEADING_COLOR] * n, radii=[0.07] * n))
        # inactive frames get zero strips, which hides the last prediction
        strips = [p for p in self._plans if p is not None]
        counts = [0 if p is None else 1 for p in self._plans]
        rec.send_columns("world/nmpc/predicted_path", indexes=[times],
                         columns=rr.LineStrips3D.columns(
                             strips=strips, colors=[PLAN_COLOR] * len(strips),
                             radii=[PLAN_RADIUS] * len(strips)).partition(counts))
        state = np.array([s for s, _eq in self._phase])
        rec.send_columns("phase_plane/beta_r/state", indexes=[times],
                         columns=rr.Points2D.columns(
                             positions=state, colors=[(20, 20, 20)] * n, radii=[-5.0] * n))
        eq = [e for _s, e in self._phase if all(math.isfinite(c) for c in e)]
        counts = [1 if all(math.isfinite(c) for c in e) else 0 for _s, e in self._phase]
        rec.send_columns("phase_plane/beta_r/equilibrium", indexes=[times],
                         columns=rr.Points2D.columns(
                             positions=np.array(eq).reshape(-1, 2),
                             colors=[TARGET_COLOR] * len(eq), radii=[-6.0] * len(eq),
                         ).partition(counts))
        for t, (shift, scale), strips, colors, radii, label_pos, labels in self._grids:
            rec.set_time(TIMELINE, duration=t)
            rec.log("phase_plane/beta_r", rr.Transform3D(translation=shift, scale=scale))
            rec.log("phase_plane/beta_r/grid", rr.LineStrips2D(strips, colors=colors,
                                                               radii=radii))
            rec.log("phase_plane/beta_r/ticks", rr.Points2D(
                label_pos, labels=labels, radii=-0.5, colors=[LABEL_COLOR],
                show_labels=True))
        if self._curves:
            curve_t = np.array([c[0] for c in self._curves])
            curves = [s for _t, c in self._curves for s in c]
            rec.send_columns("phase_plane/beta_r/activation_threshold",
                             indexes=[rr.TimeColumn(TIMELINE, duration=curve_t)],
                             columns=rr.LineStrips2D.columns(
                                 strips=curves, colors=[THRESHOLD] * len(curves),
                                 radii=[-1.5] * len(curves),
                             ).partition([len(c) for _t, c in self._curves]))
        if self._slip_vals:
            s = np.array(self._slip_vals)
            nw = len(self._wheel_names)
            for g, (group, _field, _unit) in enumerate(SLIP_SERIES):
                for c, wheel in enumerate(self._wheel_names):
                    rec.send_columns(f"{group}/{wheel}", indexes=[times],
                                     columns=rr.Scalars.columns(scalars=s[:, nw * g + c]))


def _md(text: str) -> str:
    """Plain text inside markdown: characters that would start emphasis, tables, code."""
    for ch in "\\`*_|[]<>#":
        text = text.replace(ch, "\\" + ch)
    return text


def _box_car_tyres(x, y, psi, steer):
    """Tyre footprints of the box car (plants without MJCF geometry) at its roof."""
    steer = steer if math.isfinite(steer) else 0.0
    c, s = math.cos(psi), math.sin(psi)
    centres, quats = [], []
    for lx, ly, front in ((1.35, 0.8, True), (1.35, -0.8, True), (-1.39, 0.8, False),
                          (-1.39, -0.8, False)):
        yaw = psi + (steer if front else 0.0)
        centres.append([x + c * lx - s * ly, y + s * lx + c * ly,
                        BOX_CAR_ROOF_M + WHEEL_TOP_LIFT_M])
        quats.append([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    return np.array(centres), np.array(quats)


def make_observer(record=None, spawn: bool = False, connect: str | None = None,
                  recording_name: str | None = None, **options) -> RerunObserver | None:
    """The observer for `drift-testbed run --record/--spawn/--connect`, or None.

    None when no mode is requested, so a run without flags logs nothing and pays
    nothing. `options` go to RerunObserver (scene_every, flush_every, slips); without a
    viewer to feed, samples are sent in batches of FILE_FLUSH_EVERY.
    """
    if record is None and not spawn and connect is None:
        return None
    if not spawn and connect is None:
        options.setdefault("flush_every", FILE_FLUSH_EVERY)
    rec = open_recording(record, spawn, connect, recording_name)
    return RerunObserver(rec, record_path=record, **options)
