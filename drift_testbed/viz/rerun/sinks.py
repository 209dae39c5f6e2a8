"""Opening a recording: a file, a spawned viewer or a running one."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.parse
from pathlib import Path

from controller.errors import ConfigError
from drift_testbed.viz.rerun.common import APP_ID, SPAWN_PORT, import_rerun


def _check_viewer_reachable(url: str, failure: str | None = None) -> None:
    """gRPC sinks connect lazily and retry forever: without this check a run with a
    wrong URL would log into the void without a word."""
    parsed = urllib.parse.urlparse(url.replace("rerun+", "", 1))
    host, port = parsed.hostname, parsed.port
    if not host or not port:
        raise ConfigError(f"--connect {url!r}: expected rerun+http://HOST:PORT/proxy")
    try:
        socket.create_connection((host, port), timeout=2.0).close()
    except OSError as exc:
        raise ConfigError(f"{failure or f'--connect {url}: no Rerun viewer reachable'} "
                          f"({exc.strerror or exc})") from None


def open_recording(record: str | Path | None = None, spawn: bool = False,
                   connect: str | None = None, recording_name: str | None = None):
    """A RecordingStream writing to `record` and/or a spawned or running viewer.

    Raises ConfigError (one line) if rerun is missing or a sink cannot be opened.
    """
    rr = import_rerun()
    if record is not None:
        path = Path(record)
        if not path.parent.is_dir():
            raise ConfigError(f"--record {path}: folder {path.parent} does not exist")
        try:
            # checked here: a FileSink that cannot write fails only inside set_sinks,
            # after the stream has buffered data it would then drop with a warning; the
            # probe leaves no file behind, so that a viewer that then fails to open
            # (the run goes on without Rerun) does not leave an empty .rrd
            existed = path.exists()
            path.open("ab").close()
            if not existed:
                path.unlink()
        except OSError as exc:
            raise ConfigError(f"--record {path}: cannot write: {exc.strerror}") from None
    rec = None
    try:
        sinks = [rr.FileSink(str(record))] if record is not None else []
        rec = rr.RecordingStream(APP_ID, make_default=False, make_thread_default=False)
        if spawn:
            # only start the viewer (it waits up to ~6 s for the port); it becomes one
            # more gRPC sink next to the file
            rec.spawn(port=SPAWN_PORT, connect=False, hide_welcome_screen=True)
            url = f"rerun+http://127.0.0.1:{SPAWN_PORT}/proxy"
            _check_viewer_reachable(url, "the spawned Rerun viewer did not start (no display?)")
            sinks.append(rr.GrpcSink(url))
        if connect is not None:
            _check_viewer_reachable(connect)
            sinks.append(rr.GrpcSink(connect))
        # the default blueprint follows in RerunObserver.on_start (it depends on the plant)
        rec.set_sinks(*sinks)
        if recording_name:
            rec.send_recording_name(recording_name)
    except Exception as exc:  # rerun raises plain RuntimeError/OSError variants
        if rec is not None:
            rec.disconnect()
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"rerun could not start: {type(exc).__name__}: {exc}") from None
    return rec


def rerun_cli() -> list[str] | None:
    """The command that runs the rerun CLI of the installed rerun-sdk, or None."""
    try:
        import rerun_cli  # the SDK's own CLI package (the `rerun` script runs it)
    except ImportError:
        return None
    binary = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    return [str(binary)] if binary.is_file() else [sys.executable, "-m", "rerun_cli"]


def compact_recording(path: str | Path, timeout_s: float = 300.0) -> dict:
    """Rewrite a closed .rrd with `rerun rrd optimize` (chunks merged: the live stream sends
    one small chunk per entity and flush, the viewer loads the file faster and it is ~40 %
    smaller). The original stays if anything fails. Returns {before, after, seconds, error}."""
    path = Path(path)
    out = {"before": path.stat().st_size if path.is_file() else 0, "after": None,
           "seconds": 0.0, "error": None}
    cli = rerun_cli()
    if cli is None or not path.is_file():
        out["error"] = "no rerun CLI" if cli is None else "no file"
        return out
    tmp = path.with_name(path.name + ".optimizing")
    t0 = time.perf_counter()
    env = {**os.environ, "RERUN_ANALYTICS": os.environ.get("RERUN_ANALYTICS", "0")}
    try:
        res = subprocess.run([*cli, "rrd", "optimize", str(path), "-o", str(tmp)],
                             capture_output=True, text=True, timeout=timeout_s, env=env)
        if res.returncode != 0 or not tmp.is_file() or tmp.stat().st_size == 0:
            lines = (res.stderr or "").strip().splitlines()
            out["error"] = lines[-1] if lines else f"exit status {res.returncode}"
        else:
            os.replace(tmp, path)
            out["after"] = path.stat().st_size
    except (OSError, subprocess.TimeoutExpired) as exc:
        out["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        if tmp.exists():
            tmp.unlink()
    out["seconds"] = time.perf_counter() - t0
    if out["error"]:
        print(f"rerun: {path} left uncompacted: {out['error']}", file=sys.stderr)
    return out
