"""The small derived data tables in ``data/`` (see docs/benchmark/DATA.md).

Each table is CSV with ``#`` header lines naming its source repository, commit, file and
figure, then a row of column names. :func:`load_table` checks the columns a caller needs
and raises one :class:`DataTableError` line naming the table and the missing column.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from .errors import BenchmarkError

DATA_DIR = Path(__file__).resolve().parent / "data"


class DataTableError(BenchmarkError):
    """A data table is missing, unreadable, or lacks a column."""


@dataclass(frozen=True)
class Table:
    """Columns of a table (float arrays where numeric, else str arrays) and its header."""

    name: str
    header: tuple[str, ...]
    columns: dict

    def __getitem__(self, key: str) -> np.ndarray:
        return self.columns[key]

    def where(self, **eq) -> np.ndarray:
        """Boolean mask of rows whose columns equal the given values (text compare)."""
        mask = np.ones(len(next(iter(self.columns.values()))), dtype=bool)
        for k, v in eq.items():
            col = self.columns[k]
            if col.dtype.kind == "f":
                mask &= np.isclose(col, float(v)) if v is not None else np.isnan(col)
            else:
                mask &= col == str(v)
        return mask


def parse_table(text: str, name: str, required: tuple[str, ...] = ()) -> Table:
    """Parse a table's text; check it has the ``required`` columns."""
    lines = text.splitlines()
    header = tuple(line[1:].strip() for line in lines if line.startswith("#"))
    body = [line for line in lines if line.strip() and not line.startswith("#")]
    if not body:
        raise DataTableError(f"data table {name}: no column names")
    names = [c.strip() for c in body[0].split(",")]
    for col in required:
        if col not in names:
            raise DataTableError(f"data table {name}: missing column {col!r} "
                                 f"(has {', '.join(names)})")
    rows = [r.split(",") for r in body[1:]]
    cols = {}
    for j, cname in enumerate(names):
        raw = [r[j].strip() if j < len(r) else "" for r in rows]
        try:
            cols[cname] = np.array([float(v) if v != "" else np.nan for v in raw])
        except ValueError:
            cols[cname] = np.array(raw)
    return Table(name, header, cols)


@cache
def _read(path: str) -> str:
    return Path(path).read_text()


def load_table(name: str, required: tuple[str, ...] = (), data_dir: Path | None = None
               ) -> Table:
    """The table ``data_dir/name`` (default the package's data folder)."""
    path = (data_dir or DATA_DIR) / name
    try:
        text = _read(str(path))
    except OSError as exc:
        raise DataTableError(f"data table {name}: cannot read {path} ({exc.strerror})"
                             ) from None
    return parse_table(text, name, required)


def source_of(table: Table) -> dict:
    """The header's source lines as a dict (repository, commit, files, figure)."""
    out: dict = {"files": []}
    for line in table.header:
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "file":
            out["files"].append(value.strip())
        elif key in ("source repository", "commit", "figure"):
            out[key.replace("source ", "")] = value.strip()
    return out


def linear_fit(x: np.ndarray, y: np.ndarray) -> dict:
    """Least-squares line y = slope x + intercept and the residual SD of the points."""
    slope, intercept = np.polyfit(x, y, 1)
    resid = y - (slope * x + intercept)
    return {"slope": float(slope), "intercept": float(intercept),
            "residual_sd": float(np.std(resid, ddof=2)) if len(x) > 2 else 0.0,
            "n_points": int(len(x)), "force_range_N": [float(x.min()), float(x.max())]}
