import contextlib
import fcntl
import hashlib
import io
import json
import os
import shutil
from pathlib import Path

import pytest

os.environ.setdefault("RERUN_ANALYTICS", "0")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def cached_run(tmp_path_factory):
    """cached_run(*argv) -> the folder of a finished `drift-testbed run *argv --quiet`,
    made once per test session and shared by the xdist workers (a lock per run: the
    first worker to ask runs it, the others wait for it). Keyed by the arguments, so a
    test asks for the run it needs; read-only: copy it (copied_run) before changing it."""
    from drift_testbed import cli  # after the environment above is set

    base = tmp_path_factory.getbasetemp()
    # the workers' temporary folders are siblings in one session folder
    root = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "cached-runs"
    root.mkdir(exist_ok=True)

    def run(*argv: str) -> Path:
        key = hashlib.sha1(json.dumps(argv).encode()).hexdigest()[:16]
        out = root / key
        with open(root / f"{key}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not (out / "complete.json").is_file():
                shutil.rmtree(out, ignore_errors=True)
                said = io.StringIO()
                with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
                    code = cli.main(["run", *argv, "--out", str(out), "--quiet"])
                assert code == 0, said.getvalue()
        return out

    return run


@pytest.fixture
def copied_run(cached_run, tmp_path):
    """copied_run(*argv) -> a copy of cached_run(*argv) in the test's tmp_path/run."""

    def copy(*argv: str) -> Path:
        out = tmp_path / "run"
        shutil.copytree(cached_run(*argv), out)
        return out

    return copy
