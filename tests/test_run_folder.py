"""A run folder is complete or visibly incomplete (drift_testbed.run_folder):
every reader refuses a folder without a complete record, or with a file cut or changed
after the run, in one line; a write that fails (full disk, read-only folder) says which
file, why and what was kept, and leaves nothing a reader takes as complete. One writer
per folder (drift_testbed.folder_lock)."""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import pytest

from controller.errors import ConfigError
from drift_testbed import cli, run_folder
from drift_testbed.folder_lock import LOCK_NAME, lock_output_folder
from drift_testbed.run_folder import (
    MARKER,
    STAGE_PREFIX,
    open_run_folder,
    read_run_folder,
    record_folder,
)

SHORT = Path(__file__).parent / "data" / "short-drift.toml"
# the nominal plant, the controller at work, 0.3 s: a whole run folder in a few seconds
RUN = ["run", str(SHORT), "--plant", "single-track", "--quiet", "--set", "duration_s=0.3"]


def exit_code(args) -> int:
    try:
        return cli.main(args)
    except SystemExit as exc:
        return exc.code


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("finished") / "run"
    assert cli.main([*RUN, "--out", str(out)]) == 0
    return out


@pytest.fixture
def run_copy(finished, tmp_path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    return out


def errors(err: str) -> list[str]:
    """stderr without the notes (--plant single-track drops short-drift's model)."""
    return [line for line in err.strip().splitlines() if ": note: " not in line]


def readers(run: Path, tmp_path: Path) -> list[list[str]]:
    return [["replay", str(run), "--record", str(tmp_path / "r.rrd")],
            ["phase-plane", "--from", str(run), "--at", "0.1", "--out", str(tmp_path / "p.png")]]


def assert_refused(run: Path, tmp_path: Path, capsys, *words: str) -> None:
    """Every reader refuses the folder: exit 2, one line with `words`, nothing written;
    read_run_folder (sweep resume, population, scorecards) raises."""
    capsys.readouterr()
    for args in readers(run, tmp_path):
        assert exit_code(args) == 2, args
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1, err
        assert "Traceback" not in err and "internal error" not in err, err
        for w in words:
            assert w in err, (w, err)
    assert not (tmp_path / "r.rrd").exists() and not (tmp_path / "p.png").exists()
    with pytest.raises(ConfigError):
        read_run_folder(run, "score")


def test_a_finished_run_is_a_complete_folder(finished, tmp_path, capsys):
    folder, metrics = read_run_folder(finished, "score")
    assert folder.termination == metrics["termination"] == "completed"
    assert {"timeseries.csv", "metrics.json", "states.npz", "plant.json",
            "time_history.png"} <= set(folder.files)
    for name, entry in folder.files.items():
        assert (finished / name).stat().st_size == entry["bytes"]
    # nothing of the writing is left, and the writer's lock file is hidden
    assert not [p for p in finished.iterdir() if p.name.startswith(STAGE_PREFIX)]
    assert (finished / LOCK_NAME).is_file()
    assert exit_code(readers(finished, tmp_path)[0]) == 0
    assert "interrupted" not in capsys.readouterr().err


def test_a_folder_without_its_record_is_refused(run_copy, tmp_path, capsys):
    (run_copy / MARKER).unlink()
    assert_refused(run_copy, tmp_path, capsys, "incomplete run folder", "missing: complete.json")


def test_a_killed_run_that_left_only_rows_is_refused(run_copy, tmp_path, capsys):
    # what a run killed while writing its CSV in place used to leave: whole rows, nothing else
    for p in run_copy.iterdir():
        if p.name != "timeseries.csv":
            p.unlink()
    lines = (run_copy / "timeseries.csv").read_text().splitlines()
    (run_copy / "timeseries.csv").write_text("\n".join(lines[:12]) + "\n")
    assert_refused(run_copy, tmp_path, capsys, "incomplete run folder",
                   "missing: complete.json, metrics.json, states.npz, plant.json")


@pytest.mark.parametrize("name", ["timeseries.csv", "metrics.json", "states.npz",
                                  "plant.json", "time_history.png"])
@pytest.mark.parametrize("how", ["emptied", "cut", "zeroed", "removed"])
def test_a_file_cut_or_changed_after_the_run_is_refused(run_copy, tmp_path, capsys, name, how):
    path = run_copy / name
    blob = path.read_bytes()
    if how == "emptied":  # a power loss without fsync
        path.write_bytes(b"")
    elif how == "cut":  # at a line end, so that the CSV still parses
        cut = blob[: len(blob) // 2]
        path.write_bytes(cut[: cut.rfind(b"\n") + 1] if b"\n" in cut else cut)
    elif how == "zeroed":  # same size, zeros (what some file systems leave)
        path.write_bytes(bytes(len(blob)))
    else:
        path.unlink()
    capsys.readouterr()
    # phase-plane --from reads timeseries.csv, and refuses on the record for the others
    assert_refused(run_copy, tmp_path, capsys)


def test_an_interrupted_run_is_labelled(run_copy, tmp_path, capsys):
    m = json.loads((run_copy / "metrics.json").read_text())
    m["termination"] = "interrupted"
    (run_copy / "metrics.json").write_text(json.dumps(m))
    record = json.loads((run_copy / MARKER).read_text())
    (run_copy / MARKER).unlink()
    record_folder(run_copy, "drift", termination="interrupted")
    assert set(json.loads((run_copy / MARKER).read_text())["files"]) == set(record["files"])
    capsys.readouterr()
    assert exit_code(readers(run_copy, tmp_path)[0]) == 0
    out, err = capsys.readouterr()
    assert "is an incomplete run: interrupted" in err and "an incomplete run: interrupted" in out
    assert exit_code(readers(run_copy, tmp_path)[1]) == 0
    assert "is an incomplete run: interrupted" in capsys.readouterr().err
    folder, _ = read_run_folder(run_copy, "score")
    assert folder.interrupted


def test_a_foreign_or_damaged_record_is_refused(run_copy, tmp_path, capsys):
    (run_copy / MARKER).write_text('{"complete": true}')
    assert_refused(run_copy, tmp_path, capsys, "damaged completion record")
    (run_copy / MARKER).write_text('{"complete": false, "reason": "could not write x", '
                                   '"missing": ["states.npz"]}')
    assert_refused(run_copy, tmp_path, capsys, "incomplete run folder: could not write x",
                   "missing: states.npz")


def test_a_fifo_in_place_of_a_file_is_refused_without_waiting(run_copy, tmp_path, capsys):
    (run_copy / "timeseries.csv").unlink()
    os.mkfifo(run_copy / "timeseries.csv")
    assert_refused(run_copy, tmp_path, capsys, "timeseries.csv not a regular file")


# --- writes that fail -------------------------------------------------------------------------

def _no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_disk_says_what_failed_and_what_was_kept(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    monkeypatch.setattr("drift_testbed.runs.drift.write_npz", _no_space)  # states.npz: full disk
    assert exit_code([*RUN, "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.splitlines()[-1] == (
        f"drift-testbed run: cannot write {out}/states.npz: no space left on device; kept: "
        f"timeseries.csv in {out} (an incomplete run folder: readers refuse it)"), err
    assert "please report" not in err and "internal error" not in err
    assert (out / "timeseries.csv").is_file()
    assert not [p for p in out.iterdir() if p.name.startswith(STAGE_PREFIX)]
    monkeypatch.undo()
    assert_refused(out, tmp_path, capsys, "incomplete run folder: could not write states.npz",
                   "missing: metrics.json, states.npz, plant.json")


def test_a_full_disk_at_the_first_file_keeps_the_previous_run(run_copy, tmp_path, capsys,
                                                               monkeypatch):
    before = json.loads((run_copy / MARKER).read_text())
    monkeypatch.setattr(run_folder.RunFolderWriter, "file", _failing_file)
    assert exit_code([*RUN, "--out", str(run_copy), "--set", "seed=3"]) == 1
    err = capsys.readouterr().err
    assert (f"cannot write {run_copy}/timeseries.csv: no space left on device; kept: nothing "
            f"of this run ({run_copy} still holds its previous complete run)") in err
    monkeypatch.undo()
    # the folder is the previous run, whole: its record and files unchanged
    assert json.loads((run_copy / MARKER).read_text()) == before
    read_run_folder(run_copy, "score")


def _failing_file(self, name):
    self.current = name
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.stage / name))


def test_a_folder_that_turns_read_only_mid_write(tmp_path, capsys, monkeypatch):
    # the rename into place fails (the folder was made read-only, or remounted, while the
    # run ran): the message names the file, and no record says complete
    out = tmp_path / "run"
    real = os.replace
    calls = []

    def replace(src, dst):
        calls.append(dst)
        if Path(dst).parent == out and len(calls) > 1:
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(src), str(dst))
        return real(src, dst)

    monkeypatch.setattr(run_folder.os, "replace", replace)
    assert exit_code([*RUN, "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"drift-testbed run: cannot write {out}/") and (
        ": read-only file system; kept: " in err), err
    monkeypatch.undo()
    with pytest.raises(ConfigError, match="incomplete run folder|no complete.json"):
        open_run_folder(out, "score")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders: the "
                    "mid-write case above simulates the error instead")
def test_a_read_only_out_is_refused_before_the_run(tmp_path, capsys):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        assert exit_code([*RUN, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "cannot write in" in err and len(err.strip().splitlines()) == 1
        assert list(out.iterdir()) == []
    finally:
        out.chmod(0o755)


def test_a_rerun_into_a_folder_replaces_the_record_with_its_own(run_copy):
    before = json.loads((run_copy / MARKER).read_text())
    assert cli.main([*RUN, "--out", str(run_copy), "--set", "duration_s=0.2"]) == 0
    folder, metrics = read_run_folder(run_copy, "score")
    assert folder.record != before and metrics["sim_duration_s"] == pytest.approx(0.2)


# --- one writer per folder ------------------------------------------------------------------

DRIVE_SCRIPT = "time_s,steer_wheel_rad,throttle_pct\n0,0,20\n0.2,0,20\n"


@pytest.mark.parametrize("command", ["run", "sweep", "population", "matrix", "drive",
                                     "score"])
def test_a_second_writer_is_refused_at_once(tmp_path, capsys, command):
    out = tmp_path / "out"
    script = tmp_path / "drive.csv"
    script.write_text(DRIVE_SCRIPT)
    args = {
        "run": [*RUN, "--out", str(out)],
        "sweep": ["sweep", str(SHORT), "--plant", "single-track", "--vary", "friction=1.0",
                  "--set", "duration_s=0.3", "--quiet", "--out", str(out)],
        "population": ["population", str(SHORT), "--plant", "single-track", "--drivers", "1",
                       "--quiet", "--out", str(out)],
        "matrix": ["matrix", "--scenarios", "paper-drift", "--plants", "single-track",
                   "--quiet", "--out", str(out)],
        "drive": ["drive", str(SHORT), "--plant", "single-track", "--headless", "--input",
                  f"script:{script}", "--realtime-factor", "0", "--quiet", "--out", str(out)],
        "score": ["score", "--quick", "--plants", "single-track", "--quiet", "--out",
                  str(out)],
    }[command]
    with lock_output_folder(out, "test-holder"):
        assert exit_code(args) == 2
    err = capsys.readouterr().err
    assert (f"--out {out}: another drift-testbed process is writing this folder (pid "
            f"{os.getpid()}: test-holder on ") in err
    assert len(errors(err)) == 1, err
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing else written


def test_the_lock_is_the_folders_not_the_processes(tmp_path):
    out = tmp_path / "out"
    with lock_output_folder(out, "first"):
        with pytest.raises(ConfigError, match="another drift-testbed process"):
            lock_output_folder(out, "second")
    with lock_output_folder(out, "again"):  # released at the end of the block
        pass


# a short finished drift run, shared (tests/conftest.py cached_run); each test damages a copy
NO_ASSIST = ("no-assist", "--plant", "single-track", "--set", "duration_s=0.3")


def test_replay_refuses_a_malformed_plant_record(copied_run, tmp_path, capsys):
    run = copied_run(*NO_ASSIST)
    (run / "plant.json").write_text("{bad")
    rc = cli.main(["replay", str(run), "--record", str(tmp_path / "r.rrd")])
    err = capsys.readouterr().err
    assert rc == 2 and "plant.json: not valid JSON" in err and err.count("\n") == 1


def _rewrite_column(run: Path, column: str, value: str) -> None:
    lines = (run / "timeseries.csv").read_text().splitlines()
    j = lines[0].split(",").index(column)
    out = [lines[0]]
    for line in lines[1:]:
        cells = line.split(",")
        cells[j] = value
        out.append(",".join(cells))
    (run / "timeseries.csv").write_text("\n".join(out) + "\n")


@pytest.mark.parametrize("column, value", [("speed_mps", "nan"), ("x_m", "1e308"),
                                           ("heading_rad", "")])
def test_replay_refuses_a_pose_that_no_run_writes(copied_run, tmp_path, capsys, column,
                                                  value):
    run = copied_run(*NO_ASSIST)
    _rewrite_column(run, column, value)
    rc = cli.main(["replay", str(run), "--record", str(tmp_path / "r.rrd")])
    err = capsys.readouterr().err
    assert rc == 2 and f"column {column}:" in err and "not a finite number" in err
    assert not (tmp_path / "r.rrd").exists()


def test_replay_of_a_convergence_folder_says_what_it_is(tmp_path, capsys):
    run = tmp_path / "conv"
    assert cli.main(["run", "nominal-convergence", "--out", str(run), "--quiet",
                     "--set", "duration_s=0.05"]) == 0
    capsys.readouterr()
    rc = cli.main(["replay", str(run), "--record", str(tmp_path / "r.rrd")])
    err = capsys.readouterr().err
    assert rc == 2 and "is a convergence run folder" in err


def test_replay_without_states_says_so(copied_run, tmp_path, capsys):
    run = copied_run(*NO_ASSIST)
    (run / "states.npz").unlink()
    # the run wrote one: a folder without it is damaged, named as such
    assert cli.main(["replay", str(run), "--record", str(tmp_path / "r.rrd")]) == 2
    err = capsys.readouterr().err
    assert "damaged run folder: missing states.npz" in err and err.count("\n") == 1
    # a folder whose record has none (a layout without the archive): a box car, said
    record_folder(run, "drift")
    assert cli.main(["replay", str(run), "--record", str(tmp_path / "r.rrd")]) == 0
    assert "no states.npz: box car" in capsys.readouterr().out
