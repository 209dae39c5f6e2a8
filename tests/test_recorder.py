"""The recorder's CSV: the block formatter writes exactly what the per-cell format does."""

import csv
import io

import numpy as np
import pytest

from drift_testbed.sim.recorder import BLOCK_ROWS, Recorder, _fmt


def _reference_csv(rec: Recorder) -> str:
    """The writer the recorder had before: csv.writer with _fmt per cell."""
    fh = io.StringIO(newline="")
    w = csv.writer(fh)
    w.writerow(rec.columns)
    for i in range(rec.rows):
        w.writerow([_fmt(v) for v in rec._data[i]])
    return fh.getvalue()


def _hostile_values(rng, rows: int, cols: int) -> np.ndarray:
    """Magnitudes over 30 decades, NaN, +/-inf, -0.0, integers short and long (the cases
    where %.9g and _fmt part ways)."""
    v = rng.normal(size=(rows, cols)) * 10.0 ** rng.integers(-12, 18, size=(rows, cols))
    pick = rng.random((rows, cols))
    v[pick < 0.1] = np.nan
    v[(pick >= 0.1) & (pick < 0.15)] = np.round(v[(pick >= 0.1) & (pick < 0.15)])
    v[(pick >= 0.15) & (pick < 0.17)] = -0.0
    v[(pick >= 0.17) & (pick < 0.18)] = np.inf
    v[(pick >= 0.18) & (pick < 0.19)] = -np.inf
    big = (pick >= 0.19) & (pick < 0.2)
    v[big] = rng.integers(-10**15, 10**15, size=int(big.sum()))
    v[0, :2] = [1e9, -999999999.0]
    v[-1, :2] = [1e15, 123456789.0]  # the edges of _fmt's integer rule
    return v


@pytest.mark.parametrize("cols", [2, 31])
def test_csv_is_byte_identical_to_the_per_cell_format(tmp_path, cols):
    rng = np.random.default_rng(7)
    rows = BLOCK_ROWS + 321  # more than one block
    rec = Recorder([f"c{i}" for i in range(cols)], 10)  # grown by doubling on the way
    for row in _hostile_values(rng, rows, cols):
        rec.append(dict(zip(rec.columns, row, strict=True)))
    path = tmp_path / "t.csv"
    rec.write_csv(path)
    with open(path, newline="") as fh:
        assert fh.read() == _reference_csv(rec)


def test_rows_with_other_key_layouts_land_in_their_columns():
    rec = Recorder(["a", "b", "c"], 4)
    rec.append({"a": 1.0, "b": 2.0, "c": 3.0})
    rec.append({"c": 6.0, "a": 4.0})  # another layout (a controller mode logging less)
    rec.append({"a": 7.0, "b": 8.0, "c": 9.0})
    assert rec.column("a").tolist() == [1.0, 4.0, 7.0]
    assert np.isnan(rec.column("b")[1]) and rec.column("c").tolist() == [3.0, 6.0, 9.0]


def test_one_column_keeps_the_csv_quoting_of_an_empty_cell(tmp_path):
    rec = Recorder(["a"], 2)
    rec.append({"a": np.nan})
    rec.append({"a": 2.5})
    rec.write_csv(tmp_path / "t.csv")
    with open(tmp_path / "t.csv", newline="") as fh:
        assert fh.read() == _reference_csv(rec)
