"""Preallocated per-sample logs that can be written to CSV at any time.

The rows are numbers in one preallocated array while the run runs; the text is made
once, when the CSV is written, a block of rows per string format call (one C-level
`%` per row instead of one Python call per cell; `_fmt` is the cell format, and
`format_lines` reproduces it byte for byte, tests/test_recorder.py).
"""

from __future__ import annotations

import csv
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
        self._keys: dict[tuple, list[int]] = {}  # column indices of each row-key layout
        self.rows = 0

    def append(self, values: dict) -> None:
        if self.rows == self._data.shape[0]:
            grown = np.full((2 * self.rows, len(self.columns)), np.nan)
            grown[: self.rows] = self._data
            self._data = grown
        keys = tuple(values)
        index = self._keys.get(keys)
        if index is None:  # a new layout of keys (a controller mode with other log columns)
            index = self._keys[keys] = [self._index[k] for k in keys]
        self._data[self.rows, index] = list(values.values())
        self.rows += 1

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
