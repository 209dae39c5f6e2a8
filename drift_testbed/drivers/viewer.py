"""The MuJoCo passive viewer as a run observer: a chase camera and a text overlay.

The viewer draws its own MjData, posed from the plant each frame (qpos for plants
with MJCF geometry, else the built-in rwd_car posed from x, y, heading and the
road-wheel angle as a proxy), so it never touches the simulation it shows. It is
synced every `sync_every` controller samples (default 2: 50 frames/s).

The window needs a display and OpenGL. check_display() tries both up front, in
the calling thread, and raises one ConfigError line if either is missing: the
viewer's own start-up runs in a thread whose failure would otherwise leave the
caller waiting forever.
"""

from __future__ import annotations

import copy
import math
import os
import sys
import threading

import numpy as np

from controller.errors import ConfigError
from drift_testbed.plants.mujoco.plant import yaw_quaternion
from drift_testbed.plants.mujoco.variants import build_model
from drift_testbed.sim.observer import RunObserver

CHASE_DISTANCE_M = 11.0
CHASE_ELEVATION_DEG = -14.0
# The camera follows the course angle (heading + beta), low-passed: chasing the heading
# itself would swing the view with every correction of a drift.
CHASE_FILTER_TIME_S = 0.6
PROXY_MODEL = "rwd_car"


def display_problem() -> str | None:
    """Why the viewer cannot open here, or None."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (DISPLAY is not set)"
    try:
        import glfw
    except ImportError as exc:
        return f"no GLFW ({exc})"
    previous = getattr(glfw, "ERROR_REPORTING", None)
    glfw.ERROR_REPORTING = "ignore"
    try:
        if not glfw.init():
            return "GLFW cannot initialise (no usable display)"
        glfw.window_hint(glfw.VISIBLE, glfw.FALSE)
        window = glfw.create_window(64, 64, "probe", None, None)
        if not window:
            return "no OpenGL context can be created on this display"
        glfw.destroy_window(window)
        glfw.default_window_hints()
    except Exception as exc:  # noqa: BLE001 - any failure here means: no viewer
        return f"GLFW failed: {type(exc).__name__}: {exc}"
    finally:
        if previous is not None:
            glfw.ERROR_REPORTING = previous
    return None


def check_display() -> None:
    problem = display_problem()
    if problem:
        raise ConfigError(f"the viewer cannot open: {problem}; use --headless (with --input "
                          "script:FILE or gamepad), or run under xvfb-run")


class ViewerObserver(RunObserver):
    """Shows a run in mujoco.viewer.launch_passive (see the module docstring).

    The loop's thread only leaves a snapshot (pose, row) every `sync_every` samples;
    a frame thread poses the viewer's copy and syncs it, an overlay thread sets the
    text. Both may wait for the viewer's render thread (set_texts waits for a frame:
    0.3-0.6 s under Xvfb's software OpenGL here), which the loop must never do."""

    OVERLAY_PERIOD_S = 0.1

    def __init__(self, key_callback=None, sync_every: int = 2, status=None,
                 help_text: str = ""):
        if int(sync_every) < 1:
            raise ConfigError("viewer: sync_every must be >= 1")
        self.key_callback = key_callback
        self.sync_every = int(sync_every)
        self.status = status  # callable -> extra overlay lines (e.g. real-time counts)
        self.help_text = help_text
        self.handle = None
        self.closed = False
        self.frames = 0
        self._k = 0
        self._course = None
        self._proxy = False
        self._snapshot = None
        self._new_frame = threading.Event()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    # --- hooks (the loop's thread) -----------------------------------------------------
    def on_start(self, info, plant) -> None:
        # imported here: mujoco.viewer loads GLFW, which needs a display (a headless
        # drive never opens it)
        import mujoco
        import mujoco.viewer

        self.mujoco = mujoco
        if plant.capabilities.mjcf_geometry:
            # a copy: the viewer's panels write option changes back into the model it got
            self.model = copy.copy(plant.mj_model)
        else:
            self.model = build_model(PROXY_MODEL)
            self._proxy = True
        self.data = mujoco.MjData(self.model)
        if self.model.nkey:
            mujoco.mj_resetDataKeyframe(self.model, self.data, 0)
        self._chassis = _chassis_body(self.model)
        self._steer_qpos = [self.model.jnt_qposadr[j] for j in range(self.model.njnt)
                            if self.model.joint(j).name.endswith("_steer")]
        self.sample_time_s = info.sample_time_s
        self._pose(self._pose_of(plant))
        before = set(threading.enumerate())
        self.handle = mujoco.viewer.launch_passive(
            self.model, self.data, key_callback=self.key_callback,
            show_left_ui=False, show_right_ui=False)
        # the viewer's own thread: on_end waits for it, or the interpreter's exit
        # (glfw.terminate, registered by mujoco.viewer) races its clean-up and crashes
        self._viewer_threads = [t for t in threading.enumerate() if t not in before]
        cam = self.handle.cam
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = self._chassis
        cam.distance = CHASE_DISTANCE_M
        cam.elevation = CHASE_ELEVATION_DEG
        self.label = f"{info.plant}{' (drawn as rwd_car)' if self._proxy else ''}"
        self.handle.sync()
        if hasattr(self.handle, "set_texts"):
            # returns once a frame is drawn: the window is up (and software OpenGL has
            # compiled its shaders) before the loop starts its clock
            self.handle.set_texts([(mujoco.mjtFontScale.mjFONTSCALE_150,
                                    mujoco.mjtGridPos.mjGRID_TOPLEFT, "starting", "")])
        for target in (self._frame_thread, self._overlay_thread):
            t = threading.Thread(target=target, daemon=True, name=f"viewer-{target.__name__}")
            t.start()
            self._threads.append(t)

    def on_step(self, row: dict, plant, control) -> None:
        if self.handle is None:
            return
        self._k += 1
        beta = row["sideslip_rad"]
        course = row["heading_rad"] + (beta if math.isfinite(beta) else 0.0)
        if self._course is None:
            self._course = course
        else:
            # unwrap, then low-pass (first order, sample-time steps)
            d = math.atan2(math.sin(course - self._course), math.cos(course - self._course))
            self._course += min(1.0, self.sample_time_s / CHASE_FILTER_TIME_S) * d
        if self._k % self.sync_every:
            return
        # one reference assignment: the frame threads read whole snapshots only
        self._snapshot = (self._pose_of(plant), self._course, row,
                          str(getattr(control, "mode", "-")))
        self._new_frame.set()

    def on_end(self) -> None:
        self._stop.set()
        self._new_frame.set()
        # before the window goes: a frame or overlay call in flight on a destroyed viewer
        # would crash (set_texts can take a frame's time, long under software OpenGL)
        for t in self._threads:
            t.join(timeout=30.0)
        if self.handle is not None:
            try:
                self.handle.close()
            except Exception:  # noqa: BLE001 - closing a window that is already gone
                pass
            self.handle = None
        for t in getattr(self, "_viewer_threads", []):
            t.join(timeout=30.0)

    def window_closed(self) -> str | None:
        """For LiveDriver.stop_checks: the person closed the window."""
        if self.closed or (self.handle is not None and not self.handle.is_running()):
            self.closed = True
            return "viewer closed"
        return None

    # --- the viewer's side -------------------------------------------------------------
    def _frame_thread(self) -> None:
        while not self._stop.is_set():
            self._new_frame.wait(0.2)
            self._new_frame.clear()
            snap = self._snapshot
            handle = self.handle
            if snap is None or handle is None or self._stop.is_set():
                continue
            if not handle.is_running():
                self.closed = True
                return
            pose, course, _row, _mode = snap
            with handle.lock():
                self._pose(pose)
                handle.cam.azimuth = math.degrees(course)
            handle.sync()
            self.frames += 1

    def _overlay_thread(self) -> None:
        while not self._stop.wait(self.OVERLAY_PERIOD_S):
            snap, handle = self._snapshot, self.handle
            if snap is None or handle is None or not hasattr(handle, "set_texts"):
                continue
            try:
                handle.set_texts(self._texts(snap[2], snap[3]))
            except Exception:  # noqa: BLE001 - a closing window; the frame thread notices
                return

    def _pose_of(self, plant):
        if self._proxy:
            x, y = plant.position_m()
            return (float(x), float(y), plant.heading_rad(), plant.road_wheel_angle_rad())
        return np.array(plant.qpos(), dtype=float)

    def _pose(self, pose) -> None:
        m, d = self.model, self.data
        if self._proxy:
            x, y, heading, wheel = pose
            d.qpos[0:2] = (x, y)
            d.qpos[3:7] = yaw_quaternion(heading)
            for adr in self._steer_qpos:
                d.qpos[adr] = wheel
        else:
            d.qpos[:] = pose
        self.mujoco.mj_forward(m, d)

    def _texts(self, row: dict, mode: str) -> list:
        mj = self.mujoco
        font = mj.mjtFontScale.mjFONTSCALE_150
        ref = row["sideslip_ref_rad"]
        names = ["t", "V", "beta", "beta_ref", "mode", "wheel driver / applied",
                 "pedal driver / applied"]
        values = [f"{row['time_s']:7.2f} s", f"{row['speed_mps']:6.2f} m/s",
                  f"{row['sideslip_rad']:+.3f} rad",
                  "-" if not math.isfinite(ref) else f"{ref:+.3f} rad", mode,
                  f"{row['driver_steer_rad']:+.2f} / {row['applied_steer_rad']:+.2f} rad",
                  f"{row['driver_throttle_pct']:5.1f} / {row['applied_throttle_pct']:5.1f} %"]
        if self.status is not None:
            for name, value in self.status():
                names.append(name)
                values.append(value)
        texts = [(font, mj.mjtGridPos.mjGRID_TOPLEFT, "\n".join(names), "\n".join(values))]
        if self.help_text:
            texts.append((mj.mjtFontScale.mjFONTSCALE_100, mj.mjtGridPos.mjGRID_BOTTOMLEFT,
                          self.help_text, self.label))
        return texts


def _chassis_body(model) -> int:
    for name in ("chassis", "car", "body"):
        try:
            return model.body(name).id
        except KeyError:
            continue
    return 1 if model.nbody > 1 else 0
