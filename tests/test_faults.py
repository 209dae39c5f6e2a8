"""Faults as a user's machine produces them, on real processes: SIGKILL and SIGTERM at
several points of a run's writing, two writers into one folder, a killed sweep's
workers, a file-size limit and (where this test may mount one) a full or read-only
file system. Every reader refuses what is left or labels it incomplete; nothing is
ever taken as a finished run that is not one."""

from __future__ import annotations

import contextlib
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from controller.errors import ConfigError
from drift_testbed import cli
from drift_testbed.run_folder import MARKER, read_run_folder

SHORT = Path(__file__).parent / "data" / "short-drift.toml"
# jit off: no C compile in these children (a file-size limit would stop the compiler)
RUN = ["run", str(SHORT), "--plant", "single-track", "--set", "nmpc.jit=false"]
# the runs stopped while writing: the data files and complete.json are what the points
# above stop between; no figures (matplotlib's import and draw, ~1.5 of a child's ~3 CPU s)
WRITE_RUN = [*RUN, "--no-plots", "--set", "duration_s=0.3", "--quiet"]

# A run whose writing is stopped at a chosen point: the child patches the writer to send
# itself SIGNAL (COUNT times) at POINT, then runs the command line as `drift-testbed`.
#   staging:       after timeseries.csv is staged, as states.npz is begun
#   rename-K:      before the K-th file is renamed into the run folder
#   rename-marker: before complete.json is renamed into place
CHILD = r"""
import contextlib, os, signal, sys
from pathlib import Path
point, sig, count, out = sys.argv[1], getattr(signal, sys.argv[2]), int(sys.argv[3]), sys.argv[4]
from drift_testbed import cli
from drift_testbed import run_folder

def hit():
    for _ in range(count):
        os.kill(os.getpid(), sig)
        for _ in range(1000):  # let the handler run here
            pass

if point == "staging":
    real = run_folder.RunFolderWriter.file
    @contextlib.contextmanager
    def file(self, name):
        with real(self, name) as path:
            if name == "states.npz":
                hit()
            yield path
    run_folder.RunFolderWriter.file = file
else:
    which = point.split("-", 1)[1]
    real_replace, seen = os.replace, []
    def replace(src, dst):
        dst = Path(dst)
        if dst.parent == Path(out):
            seen.append(dst.name)
            if (which == "marker" and dst.name == run_folder.MARKER) or (
                    which != "marker" and len(seen) == int(which)):
                hit()
        return real_replace(src, dst)
    os.replace = replace
sys.argv = ["drift-testbed", *sys.argv[5:]]
sys.exit(cli.console_main())
"""


def child_env() -> dict:
    # CI may start us with SIGINT ignored; and no Rerun analytics, no display
    return {**os.environ, "RERUN_ANALYTICS": "0", "MPLBACKEND": "Agg"}


def run_child(point: str, sig: str, count: int, out: Path, *args: str):
    return subprocess.run([sys.executable, "-c", CHILD, point, sig, str(count), str(out),
                           *args], capture_output=True, text=True, timeout=300,
                          env=child_env(), preexec_fn=_default_signals)


def _default_signals() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def reader_codes(run: Path, tmp_path: Path, capsys) -> list[tuple[int, str]]:
    """(exit code, stderr) of replay and phase-plane --from on `run`."""
    out = []
    for args in (["replay", str(run), "--record", str(tmp_path / "r.rrd")],
                 ["phase-plane", "--from", str(run), "--at", "0.1", "--out",
                  str(tmp_path / "p.png")]):
        capsys.readouterr()
        out.append((cli.main(args), capsys.readouterr().err))
    return out


def assert_refused(run: Path, tmp_path: Path, capsys, *words: str) -> None:
    for code, err in reader_codes(run, tmp_path, capsys):
        assert code == 2, err
        assert len(err.strip().splitlines()) == 1 and "internal error" not in err, err
        for w in words:
            assert w in err, (w, err)
    with pytest.raises(ConfigError):
        read_run_folder(run, "score")


WRITE_POINTS = ["staging", "rename-1", "rename-3", "rename-marker"]


@pytest.mark.parametrize("point", WRITE_POINTS)
def test_sigkill_while_writing_leaves_a_folder_every_reader_refuses(tmp_path, capsys, point):
    out = tmp_path / "run"
    res = run_child(point, "SIGKILL", 1, out, *WRITE_RUN, "--out", str(out))
    assert res.returncode == -signal.SIGKILL, res.stderr
    assert not (out / MARKER).exists()
    assert_refused(out, tmp_path, capsys, "incomplete run folder", "no complete.json")


@pytest.mark.parametrize("point", WRITE_POINTS)
def test_sigterm_while_writing_finishes_the_folder_then_exits_143(tmp_path, capsys, point):
    out = tmp_path / "run"
    res = run_child(point, "SIGTERM", 1, out, *WRITE_RUN, "--out", str(out))
    assert res.returncode == 143, res.stderr
    assert "finishing writing" in res.stderr and "was finished first" in res.stderr
    folder, metrics = read_run_folder(out, "score")  # complete, and what it says is true
    assert folder.termination == metrics["termination"] == "completed"
    for code, err in reader_codes(out, tmp_path, capsys):
        assert code == 0, err


def test_a_second_sigterm_while_writing_stops_and_says_interrupted(tmp_path, capsys):
    out = tmp_path / "run"
    res = run_child("staging", "SIGTERM", 2, out, *WRITE_RUN, "--out", str(out))
    assert res.returncode == 143, res.stderr
    record = json.loads((out / MARKER).read_text())
    assert record["complete"] is False and list(record["files"]) == ["timeseries.csv"]
    assert record["reason"] == "interrupted by SIGTERM while writing states.npz"
    assert_refused(out, tmp_path, capsys,
                   "incomplete run folder: interrupted by SIGTERM while writing states.npz",
                   "missing: metrics.json, states.npz, plant.json")


def start_run(out: Path, duration_s: float = 60.0, *extra: str) -> subprocess.Popen:
    # no figures: an interrupted run's are tests/test_interrupt.py's
    return subprocess.Popen([sys.executable, "-m", "drift_testbed.cli", *RUN, "--no-plots",
                             "--set", f"duration_s={duration_s}", "--out", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=child_env(), preexec_fn=_default_signals)


def wait_for_loop(p: subprocess.Popen) -> None:
    """Until the run's loop itself runs (a progress line past t = 0)."""
    deadline = time.monotonic() + 240
    for line in p.stderr:
        if "t = " in line and "t =   0.0" not in line:
            return
        assert time.monotonic() < deadline
    raise AssertionError(f"the run ended before its loop was seen (rc {p.wait()})")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_a_run_killed_in_its_loop(tmp_path, capsys, sig):
    out = tmp_path / "run"
    p = start_run(out)
    wait_for_loop(p)
    p.send_signal(sig)
    _, err = p.communicate(timeout=240)
    if sig == signal.SIGKILL:
        assert p.returncode == -signal.SIGKILL
        assert_refused(out, tmp_path, capsys, "incomplete run folder")
        return
    # SIGTERM as Ctrl-C: the run up to then is kept and says `interrupted`
    assert p.returncode == 143, err
    assert "interrupted at t = " in err
    folder, metrics = read_run_folder(out, "score")
    assert folder.interrupted and metrics["termination"] == "interrupted"
    assert 0 < metrics["sim_duration_s"] < 60
    assert metrics["events"][-1]["text"] == "interrupted by SIGTERM"
    for code, text in reader_codes(out, tmp_path, capsys):
        assert code == 0 and "is an incomplete run: interrupted" in text, text


def test_two_writers_into_one_folder(tmp_path, capsys):
    out = tmp_path / "run"
    first = start_run(out, 40.0)
    wait_for_loop(first)  # it holds the folder's lock by now
    second = subprocess.run([sys.executable, "-m", "drift_testbed.cli", *RUN, "--set",
                             "duration_s=0.3", "--out", str(out), "--quiet"],
                            capture_output=True, text=True, timeout=240, env=child_env())
    assert second.returncode == 2
    errors = [line for line in second.stderr.splitlines() if ": note: " not in line]
    assert errors == [f"drift-testbed run: error: --out {out}: another drift-testbed process "
                      f"is writing this folder (pid {first.pid}: run on "
                      f"{os.uname().nodename}); wait for it to end or choose another folder"]
    # the holder dies without a word: its lock goes with it, and the next writer runs
    first.kill()
    first.communicate(timeout=60)
    assert cli.main([*RUN, "--set", "duration_s=0.3", "--out", str(out), "--quiet"]) == 0
    read_run_folder(out, "score")


# --- a killed sweep leaves no workers ----------------------------------------------------------

def _children(pid: int) -> list[int]:
    kids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            with contextlib.suppress(OSError, IndexError, ValueError):
                stat = (entry / "stat").read_text()
                if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                    kids.append(int(entry.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"  # a zombie has exited (and waits for init to reap it)


def _still_alive_after(pids: list[int], seconds: float) -> list[int]:
    """The pids that have not exited within `seconds` (polled: most exit in a fraction)."""
    deadline = time.monotonic() + seconds
    while (alive := [k for k in pids if _alive(k)]) and time.monotonic() < deadline:
        time.sleep(0.1)
    return alive


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_a_sigkilled_sweep_leaves_no_worker_running(tmp_path):
    out, tmp = tmp_path / "sweep", tmp_path / "tmp"  # tmp: the workers' temporary folders
    tmp.mkdir()
    p = subprocess.Popen([sys.executable, "-m", "drift_testbed.cli", "sweep", str(SHORT),
                          "--plant", "single-track", "--set", "duration_s=600", "--vary",
                          "friction=0.9,1.0", "--workers", "2", "--no-plots", "--quiet",
                          "--out", str(out)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, env={**child_env(), "TMPDIR": str(tmp)})
    try:
        deadline = time.monotonic() + 240
        workers: list[int] = []
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.5)
            workers = [k for k in _children(p.pid)
                       if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes()]
        assert len(workers) == 2, "the pool's workers never started"
        time.sleep(3.0)  # computing their runs now
        helpers = _children(p.pid)  # the workers and multiprocessing's resource tracker
        p.kill()
        p.wait(timeout=60)
        assert _still_alive_after(helpers, 5.0) == []
        assert list(tmp.iterdir()) == []  # the workers removed their run folders
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


# --- the user's disk: full, too small, read-only -------------------------------------------------

def test_a_file_size_limit_is_the_users_disk_not_a_defect(tmp_path, capsys):
    # a real write error from the kernel (EFBIG past RLIMIT_FSIZE), in the middle of the
    # figures: the finished files are kept, the folder refused as incomplete
    out = tmp_path / "run"

    def limit() -> None:
        _default_signals()
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))

    res = subprocess.run([sys.executable, "-m", "drift_testbed.cli", *RUN, "--set",
                          "duration_s=0.3", "--quiet", "--out", str(out)],
                         capture_output=True, text=True, timeout=240, env=child_env(),
                         preexec_fn=limit)
    assert res.returncode == 1, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith(f"drift-testbed run: cannot write {out}/time_history.png: file too "
                           "large; kept: "), last
    assert "internal error" not in res.stderr and "please report" not in res.stderr
    assert "Traceback" not in res.stderr
    assert (out / "timeseries.csv").is_file() and (out / "metrics.json").is_file()
    assert_refused(out, tmp_path, capsys, "incomplete run folder")


@contextlib.contextmanager
def small_file_system(tmp_path: Path, options: str):
    """A tmpfs mounted at tmp_path/fs with `options`, where the test may mount one."""
    where = tmp_path / "fs"
    where.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)],
                         capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({res.stderr.strip() or res.returncode}): "
                    "the monkeypatched and file-size-limit cases stand in")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def test_a_full_disk_is_said_in_one_line(tmp_path, capsys):
    with small_file_system(tmp_path, "size=96k") as fs:
        out = fs / "run"
        res = subprocess.run([sys.executable, "-m", "drift_testbed.cli", *RUN, "--set",
                              "duration_s=0.3", "--quiet", "--out", str(out)],
                             capture_output=True, text=True, timeout=240, env=child_env())
        assert res.returncode == 1, res.stderr
        last = res.stderr.strip().splitlines()[-1]
        # the file, or the folder where the figures' writer removed its half-written one
        assert last.startswith(f"drift-testbed run: cannot write {out}") and (
            ": no space left on device" in last and "; kept: " in last), last
        assert "internal error" not in res.stderr and "Traceback" not in res.stderr
        assert_refused(out, tmp_path, capsys, "incomplete run folder")


def test_a_read_only_file_system_is_refused_before_the_run(tmp_path, capsys):
    with small_file_system(tmp_path, "size=64k,ro") as fs:
        assert cli.main([*RUN, "--set", "duration_s=0.3", "--quiet", "--out",
                         str(fs / "run")]) == 2
        err = capsys.readouterr().err
        errors = [line for line in err.splitlines() if ": note: " not in line]
        assert errors == [f"drift-testbed run: error: --out {fs / 'run'}: cannot write in {fs} "
                          "(Read-only file system)"], err


# --- input paths that are not regular files -------------------------------------------------

@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
def test_an_input_that_is_not_a_regular_file_is_refused_before_it_is_read(tmp_path, kind):
    path = {"fifo": tmp_path / "script.csv", "device": Path("/dev/zero"),
            "folder": tmp_path}[kind]
    if kind == "fifo":
        os.mkfifo(path)  # reading it would wait for a writer for ever
    what = {"fifo": "is a FIFO (named pipe)", "device": "is a character device",
            "folder": "is a folder"}[kind]
    for args in (["drive", str(SHORT), "--plant", "single-track", "--headless", "--input",
                  f"script:{path}", "--out", str(tmp_path / "d")],
                 ["run", str(path) if kind != "folder" else str(tmp_path / "x.toml"),
                  "--out", str(tmp_path / "r")]):
        if kind == "folder" and args[0] == "run":
            (tmp_path / "x.toml").mkdir()
        res = subprocess.run([sys.executable, "-m", "drift_testbed.cli", *args],
                             capture_output=True, text=True, timeout=120, env=child_env())
        assert res.returncode == 2, res.stderr
        errors = [line for line in res.stderr.splitlines() if ": note: " not in line]
        assert len(errors) == 1 and "internal error" not in errors[0], res.stderr
        if args[0] == "drive":
            assert what in errors[0], errors
        assert not (tmp_path / "d").exists() and not (tmp_path / "r").exists()


def test_sigterm_stops_a_sweep_like_ctrl_c(tmp_path):
    out, tmp = tmp_path / "sweep", tmp_path / "tmp"  # tmp: the workers' temporary folders
    tmp.mkdir()
    p = subprocess.Popen([sys.executable, "-m", "drift_testbed.cli", "sweep", str(SHORT),
                          "--plant", "single-track", "--set", "duration_s=600", "--set",
                          "nmpc.jit=false", "--vary", "friction=0.9,1.0", "--workers", "2",
                          "--no-plots", "--out", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True,
                         env={**child_env(), "TMPDIR": str(tmp)}, preexec_fn=_default_signals)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and not [
            k for k in _children(p.pid) if b"spawn_main" in _cmdline(k)]:
        time.sleep(0.5)
    time.sleep(3.0)
    helpers = _children(p.pid)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=240)
    assert p.returncode == 143, err
    assert "interrupted: 0/2 runs finished and kept" in err
    assert (out / "results.csv").is_file() and (out / "summary.json").is_file()
    # polled: multiprocessing's resource tracker ends only once the sweep has exited
    assert [(k, _cmdline(k)) for k in _still_alive_after(helpers, 5.0)] == []
    # asked like Ctrl-C (not terminated), the workers removed their run folders
    assert list(tmp.iterdir()) == []


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""
