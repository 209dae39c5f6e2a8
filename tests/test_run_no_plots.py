"""`drift-testbed run --no-plots`: the run's data without its figures (as `sweep --no-plots`
does for each run), for drift and convergence scenarios."""

from __future__ import annotations

from pathlib import Path

import pytest

from drift_testbed import cli

SHORT = Path(__file__).parent / "data" / "short-drift.toml"


@pytest.mark.parametrize("scenario, data", [
    (str(SHORT), ("metrics.json", "timeseries.csv", "states.npz", "plant.json")),
    ("nominal-convergence", ("metrics.json", "timeseries.csv")),
])
def test_run_without_plots_writes_the_data_only(scenario, data, tmp_path, capsys):
    args = ["run", scenario, "--plant", "single-track", "--set", "duration_s=0.5", "--quiet"]
    assert cli.main([*args, "--no-plots", "--out", str(tmp_path / "bare")]) == 0
    wrote = capsys.readouterr().out.splitlines()[-1]
    assert wrote.startswith("wrote ") and wrote.endswith(data[-1])  # no "and plots"
    # and the folder's completion record (complete.json); hidden: its writer's lock file
    assert sorted(p.name for p in (tmp_path / "bare").iterdir()
                  if not p.name.startswith(".")) == sorted([*data, "complete.json"])
    assert cli.main([*args, "--out", str(tmp_path / "full")]) == 0
    assert list((tmp_path / "full").glob("*.png"))
