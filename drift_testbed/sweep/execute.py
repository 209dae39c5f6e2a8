"""Executing sweep runs: one pure function per run, on local processes or a Dask cluster.

execute_run(task) -> dict carries the scenario *text* (not a path) and returns the
files as bytes, so a remote cluster needs no shared file system, and a local and a
Dask run of the same sweep produce the same rows. Workers find plants and
controllers through the entry-point registries of their own environment.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
import urllib.parse
from pathlib import Path

from controller.errors import ConfigError
from drift_testbed.config import apply_overrides, apply_patch, parse_toml
from drift_testbed.run_folder import MARKER
from drift_testbed.runs.drift import run_drift, write_drift_outputs
from drift_testbed.scenario import scenario_from_dict, switch_plant
from drift_testbed.sim import interrupt
from drift_testbed.tasks.api import verdict_of
from drift_testbed.viz.rerun import rerun_available
from drift_testbed.viz.rerun.observer import make_observer


def execute_run(task: dict) -> dict:
    """Run one sweep point and return its row and files (bytes); never writes to DIR.

    task: scenario_text, scenario_source, overrides, run_id, plots, record; optional
    keep (the output file names to return; default all). A run's success is its
    scenario task's verdict (metrics.json "verdict"). Top-level so pools and Dask pickle
    it by reference.
    """
    out: dict = {"run_id": task["run_id"], "files": {}, "metrics": None, "error": ""}
    with tempfile.TemporaryDirectory(prefix="drift-sweep-") as tmp, _in_progress(tmp):
        tmp = Path(tmp)
        rrd = tmp / "failure.rrd"
        try:
            sc = build_scenario(task["scenario_text"], task["scenario_source"],
                                list(task["overrides"]), task.get("plant"),
                                task.get("scenario_patch"))
            if sc.kind != "drift":
                raise ConfigError(f"{sc.source}: sweeps need kind = 'drift', got {sc.kind!r}")
            observer = _recording_observer(rrd) if task["record"] else None
            result = run_drift(sc, observer=observer)
            if result.interrupted:
                # Ctrl-C reached the worker: this run is unfinished and must not be kept.
                out["interrupted"] = True
                return out
            # not flushed (7 fsyncs, ~30 ms a run here): the folder is read back below and
            # removed; the parent stores the files flushed (run_folder.write_run_folder)
            write_drift_outputs(tmp / "out", sc, result, plots=task["plots"], durable=False)
            metrics = result.metrics
        except Exception as exc:  # noqa: BLE001 - a failing run is a result, not a crash
            out["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
            out["success"], out["failure_reason"] = False, "error"
            return out
        out["metrics"] = metrics
        verdict = verdict_of(metrics)
        out["success"], out["failure_reason"] = bool(verdict["passed"]), verdict["reason"]
        keep = task.get("keep")
        for f in sorted((tmp / "out").iterdir()):
            # the worker's own complete.json stays behind: whoever stores the files writes
            # the folder's (write_run_folder refuses a MARKER among them)
            if f.name != MARKER and (keep is None or f.name in keep):
                out["files"][f.name] = f.read_bytes()
        if task["record"] and not out["success"] and rrd.exists():
            out["files"]["failure.rrd"] = rrd.read_bytes()
    return out


# the temporary folders of the runs this process is computing (exit_with_parent removes
# them when it ends a worker whose sweep is gone)
_RUN_FOLDERS: set[str] = set()


@contextlib.contextmanager
def _in_progress(folder: str):
    _RUN_FOLDERS.add(folder)
    try:
        yield
    finally:
        _RUN_FOLDERS.discard(folder)


def run_task(plan, text: str, source: str, plant: str | None, *, plots: bool = False,
             record: bool = False, keep: list[str] | None = None) -> dict:
    """execute_run's task for a RunPlan (sweep.plan) of the scenario text from `source`."""
    task = {"run_id": plan.run_id, "scenario_text": text, "scenario_source": source,
            "overrides": list(plan.overrides), "scenario_patch": plan.scenario_patch,
            "plant": plant, "plots": plots, "record": record}
    if keep is not None:
        task["keep"] = keep
    return task


def plan_scenario(plan, text: str, source: str, plant: str | None = None):
    """The scenario of a RunPlan, as its worker builds it (checked up front by callers)."""
    return build_scenario(text, source, list(plan.overrides), plant, plan.scenario_patch)


def build_scenario(text: str, source: str, overrides: list[str], plant: str | None = None,
                   patch: dict | None = None):
    """A sweep run's scenario from the scenario text, its overrides, an optional plant
    switch and fields given as data (`patch`, set last), the same in the parent, which
    checks every run up front, and in workers."""
    data = parse_toml(text, source)
    if plant is not None:
        data, _ = switch_plant(data, plant)
    data = apply_overrides(data, overrides)
    if patch:
        data = apply_patch(data, patch)
    return scenario_from_dict(data, source)


def _recording_observer(path: Path):
    if not rerun_available():
        return None
    try:
        return make_observer(record=path)
    except ConfigError as exc:  # a failed recording must not fail the run it records
        print(f"sweep: warning: no recording for {path.parent.name}: {exc}", file=sys.stderr)
        return None


def recording_available() -> bool:
    # drift_testbed.viz.rerun imports without rerun-sdk (it loads rerun lazily): ask it
    return rerun_available()


def local_results(tasks: list[dict], workers: int):
    """Yield execute_run results as they finish, from a pool of `workers` processes."""
    # spawn: workers start clean (no inherited MuJoCo/CasADi state or threads), the
    # same situation as on Dask workers. Each worker ends itself when this process is
    # gone (exit_with_parent): a killed sweep leaves no orphans computing.
    ex = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                initializer=exit_with_parent, initargs=(os.getpid(),))
    futures = [ex.submit(execute_run, t) for t in tasks]
    done = False
    try:
        for fut in cf.as_completed(futures):
            yield _result_or_failure(fut, tasks, futures)
        done = True
    finally:
        if done:
            ex.shutdown(wait=True)
        else:
            _stop_workers(ex)


# how often a pool worker checks that the sweep's process is still there
PARENT_CHECK_S = 0.5


def exit_with_parent(parent_pid: int) -> None:
    """Pool worker initializer: a daemon thread that ends this worker at once when the
    process that started it is gone (SIGKILL, a crash: nothing else would stop a worker
    mid-run, and it would compute on for minutes). The parent is gone when this process
    was handed to another (getppid changes: init or a subreaper). A thread, not
    prctl(PR_SET_PDEATHSIG): that fires when the *thread* that started the worker ends,
    which in a process pool is not the main thread."""

    def watch() -> None:
        while True:
            time.sleep(PARENT_CHECK_S)
            if os.getppid() != parent_pid:
                # the run is not kept: only its temporary folder is owed a cleanup
                for folder in list(_RUN_FOLDERS):
                    shutil.rmtree(folder, ignore_errors=True)
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _stop_workers(ex) -> None:
    """An interrupted sweep: a terminal's Ctrl-C reached the workers too (same process
    group) and they end their run within a step. A SIGTERM (kill, timeout, a batch
    scheduler) came to this process alone: the workers are asked as Ctrl-C asks them
    (SIGINT), so that they too end within a step and remove their temporary folders
    (terminated, they leave them behind). A SIGINT sent to this process alone (kill -INT)
    reached no worker, and waiting for them would hang. So wait WORKER_STOP_S, then
    terminate what is left (their unfinished runs were not kept anyway: a resumed sweep
    recomputes them)."""
    processes = list(getattr(ex, "_processes", {}).values())  # CPython's pool internals
    with _broken_pipes_ignored():
        ex.shutdown(wait=False, cancel_futures=True)
        if interrupt.last_signal() == signal.SIGTERM:
            for proc in processes:
                if proc.exitcode is None:
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(proc.pid, signal.SIGINT)
        _wait_for_exit(processes, WORKER_STOP_S)
        for proc in processes:
            if proc.exitcode is None:
                proc.terminate()
        _wait_for_exit(processes, 5.0)
        manager = getattr(ex, "_executor_manager_thread", None)
        if manager is not None:
            manager.join(5.0)


@contextlib.contextmanager
def _broken_pipes_ignored():
    """SIGPIPE ignored while a stopped pool winds down: its manager thread writes to the
    pipes of workers that are gone, and the command line's SIGPIPE default (cli) would
    kill the sweep there instead of letting it keep its results (an EPIPE the pool
    handles)."""
    if (not hasattr(signal, "SIGPIPE")
            or threading.current_thread() is not threading.main_thread()):
        yield
        return
    previous = signal.signal(signal.SIGPIPE, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGPIPE, previous)


def _wait_for_exit(processes, seconds: float) -> None:
    # polls exitcode: join() can return early once the pool has closed its sentinels
    end = time.monotonic() + seconds
    while any(proc.exitcode is None for proc in processes) and time.monotonic() < end:
        time.sleep(0.05)


WORKER_STOP_S = 5.0


def _result_or_failure(fut, tasks, futures) -> dict:
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 - worker died: report, keep the sweep going
        task = tasks[futures.index(fut)]
        return {"run_id": task["run_id"], "lost": f"{type(exc).__name__}: {exc}"}


WORKER_WAIT_S = 30.0
CONNECT_WAIT_S = 20.0


def _connect(client_class, address: str):
    """A Dask client, ConfigError within CONNECT_WAIT_S otherwise. Client's own timeout
    does not bound the handshake: something listening at the address that does not
    speak Dask would keep it waiting, so the connection is made in a daemon thread
    (left behind if it hangs; it does not keep the process alive)."""
    box: dict = {}

    def connect() -> None:
        try:
            box["client"] = client_class(address, timeout="10s")
        except Exception as exc:  # noqa: BLE001 - reported below, in one line
            box["error"] = exc

    thread = threading.Thread(target=connect, name="dask-connect", daemon=True)
    thread.start()
    thread.join(CONNECT_WAIT_S)
    if "client" in box:
        return box["client"]
    exc = box.get("error", f"no answer within {CONNECT_WAIT_S:g} s")
    raise ConfigError(f"--scheduler {address}: cannot connect ({exc})")


def _refuse_if_nothing_listens(address: str) -> None:
    """ConfigError at once where a tcp:// address refuses the connection. Dask's Client
    retries a refused address until its own timeout (10 s) before it says so: a wait that
    tells a user who mistyped the port nothing. Anything else (no answer, a name that does
    not resolve, another protocol) is left to _connect and its bounded wait."""
    parsed = urllib.parse.urlparse(address if "://" in address else f"tcp://{address}")
    try:
        port = parsed.port
    except ValueError:  # not a port number
        return
    if parsed.scheme != "tcp" or port is None:
        return
    try:
        with socket.create_connection((parsed.hostname or "127.0.0.1", port),
                                      timeout=CONNECT_WAIT_S):
            pass
    except ConnectionRefusedError:
        raise ConfigError(f"--scheduler {address}: cannot connect (connection refused: "
                          "nothing listens at that address)") from None
    except OSError:
        return


def dask_results(tasks: list[dict], address: str):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ConfigError("--scheduler needs Dask: pip install 'drift-testbed[cluster]'") from None
    _refuse_if_nothing_listens(address)
    client = _connect(Client, address)
    try:
        # a scheduler without workers would leave the sweep waiting with no progress
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"--scheduler {address}: no worker joined within "
                              f"{WORKER_WAIT_S:g} s ({exc or 'timed out'}); start "
                              "`dask worker ADDRESS` on the cluster") from None
        futures = client.map(execute_run, tasks, pure=False,
                             key=[f"drift-run-{t['run_id']}" for t in tasks])
        try:
            for fut in as_completed(futures):
                yield _result_or_failure(fut, tasks, futures)
        finally:
            client.cancel(futures)
    finally:
        client.close()
