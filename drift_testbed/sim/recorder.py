"""Preallocated per-sample logs that can be written to CSV at any time.

The rows are numbers in one preallocated array while the run runs; the text is made
once, when the CSV is written, a block of rows per string format call (one C-level
`%` per row instead of one Python call per cell; `_fmt` is the cell format, and
`format_lines` reproduces it byte for byte, tests/test_recorder.py).

The closed loop writes each sample with `write_sample`: its own columns by position and
the controller's log by column index, straight into the array (no dict per sample), and
hands observers a `RowView` of that row.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

import numpy as np

# rows per write(): an interrupted write keeps whole blocks, and a block's text stays small
BLOCK_ROWS = 2000
# integers from here up are written in full by _fmt but in exponent form by %.9g
_EXPONENT_FROM = 1e9


class Recorder:
    """Fixed columns, preallocated rows (grown by doubling if a run is longer)."""

    def __init__(self, columns: list[str], capacity: int):
        self.columns = list(columns)
        self._index = {c: i for i, c in enumerate(self.columns)}
        self._data = np.full((max(capacity, 1), len(self.columns)), np.nan)
        self._flat = memoryview(self._data).cast("B").cast("d")  # the same memory, by cell
        self._keys: dict[tuple, list[int]] = {}  # column indices of each row-key layout
        self.rows = 0

    def _next_row(self) -> int:
        if self.rows == self._data.shape[0]:
            grown = np.full((2 * self.rows, len(self.columns)), np.nan)
            grown[: self.rows] = self._data
            self._data = grown
            self._flat = memoryview(self._data).cast("B").cast("d")
        return self.rows

    def _layout(self, keys: tuple) -> list[int]:
        index = self._keys.get(keys)
        if index is None:  # a new layout of keys (a controller mode with other log columns)
            index = self._keys[keys] = [self._index[k] for k in keys]
        return index

    def append(self, values: dict) -> None:
        row = self._next_row()
        self._data[row, self._layout(tuple(values))] = list(values.values())
        self.rows += 1

    def write_sample(self, leading, log: dict) -> RowView:
        """One row: `leading` are the values of the first len(leading) columns in order,
        `log` sets columns by name (after `leading`: a name in both takes log's value);
        the other cells stay NaN. Returns the row as a RowView.

        The cells are set one by one through a memoryview of the array (a Python float
        each, ~50 ns) instead of numpy's sequence conversion of the row (~9 us); a value
        the memoryview refuses (None, a string numpy would parse) takes numpy's path, so
        what is stored is what `append` stores."""
        row = self._next_row()
        base = row * len(self.columns)
        flat = self._flat
        try:
            for i, v in enumerate(leading):
                flat[base + i] = v
            if log:
                for i, v in zip(self._layout(tuple(log)), log.values(), strict=True):
                    flat[base + i] = v
        except TypeError:
            self._data[row, : len(leading)] = list(leading)
            if log:
                self._data[row, self._layout(tuple(log))] = list(log.values())
        self.rows += 1
        return RowView(flat, base, self._index)

    def __getstate__(self) -> dict:  # a memoryview does not pickle: rebuilt on load
        return {k: v for k, v in self.__dict__.items() if k != "_flat"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._flat = memoryview(self._data).cast("B").cast("d")

    def column(self, name: str) -> np.ndarray:
        return self._data[: self.rows, self._index[name]]

    def write_csv(self, path: Path) -> None:
        """Write all rows; NaN is written as an empty cell."""
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(self.columns)
            if len(self.columns) < 2:  # csv quotes a lone empty cell: its own writer
                for i in range(self.rows):
                    writer.writerow([_fmt(v) for v in self._data[i]])
                return
            for start in range(0, self.rows, BLOCK_ROWS):
                lines = format_lines(self._data[start:min(start + BLOCK_ROWS, self.rows)])
                fh.write("".join(line + "\r\n" for line in lines))  # csv.writer's terminator

    def write_rows(self, writer, lead: list | None = None) -> None:
        """Append the rows to a csv writer, each preceded by the `lead` cells."""
        lead = lead or []
        if len(self.columns) < 2:
            for i in range(self.rows):
                writer.writerow(lead + [_fmt(v) for v in self._data[i]])
            return
        for line in format_lines(self._data[: self.rows]):
            writer.writerow(lead + line.split(","))


class RowView(Mapping):
    """One recorded row read by column name (a Mapping of every column to its float; NaN
    where the sample set nothing). It reads the recorder's memory, which the row's
    sample never writes again, so it can be kept (a viewer thread's snapshot)."""

    __slots__ = ("_flat", "_base", "_index")

    def __init__(self, flat: memoryview, base: int, index: dict[str, int]):
        self._flat, self._base, self._index = flat, base, index

    def __getitem__(self, key: str) -> float:
        return self._flat[self._base + self._index[key]]

    def __iter__(self):
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)

    def __repr__(self) -> str:
        return f"RowView({dict(self)})"


def format_lines(block: np.ndarray) -> list[str]:
    """Each row of `block` as its CSV line (cells joined by ',', no terminator), exactly as
    the cells would be formatted by _fmt and joined by csv.writer (two columns or more:
    csv quotes a lone empty cell)."""
    block = np.asarray(block, dtype=float)
    data = block + 0.0  # -0.0 + 0.0 = 0.0: _fmt writes an integral -0.0 as "0"
    fmt = ",".join(["%.9g"] * data.shape[1])
    # NaN: "nan" from %.9g is the only cell text containing "nan"; emptied per line below
    lines = [(fmt % tuple(row)).replace("nan", "") for row in data.tolist()]
    with np.errstate(invalid="ignore"):
        big = np.abs(data)
        special = (big >= _EXPONENT_FROM) & (big < 1e15) & (np.floor(data) == data)
    for i in np.flatnonzero(special.any(axis=1)):
        lines[i] = ",".join(_fmt(v) for v in block[i])
    return lines


def _fmt(v: float) -> str:
    if np.isnan(v):
        return ""
    if float(v).is_integer() and abs(v) < 1e15:
        return str(int(v))
    return f"{v:.9g}"
