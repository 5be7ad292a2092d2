"""Protocol and result CSV files (and Parquet, where pyarrow is installed).

A protocol CSV has a header and the columns ``t,f_act,cmd_length`` (s,
fraction, nm; other columns are ignored) at a uniform time step, which is the
model's dt. A result CSV has a header and one row per protocol row. Both are read
and written by column (numpy's C reader in, ``repr`` by column out), exact on a round
trip. :func:`read_protocol` / :func:`write_result` also take ``*.parquet`` paths.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .simulate import OUTPUT_COLUMNS

PROTOCOL_COLUMNS = ("t", "f_act", "cmd_length")
#: Relative tolerance on the spacing of the time column.
UNIFORM_TIME_RTOL = 1e-6


class ProtocolError(ValueError):
    """A protocol file is unusable; the message names the file, row and column."""


@dataclass(frozen=True)
class Protocol:
    """A uniform-step protocol: times t (s), activations f_act, commands cmd_length (nm)."""

    t: np.ndarray
    f_act: np.ndarray
    cmd_length: np.ndarray
    dt_s: float


def read_protocol_csv(path: str | Path) -> Protocol:
    """Read and validate a protocol CSV (see the module docstring).

    dt is the mean spacing of the time column rounded to 12 significant
    digits; every spacing must match it within UNIFORM_TIME_RTOL. The file must be
    UTF-8 text (a byte-order mark is accepted). The numbers are parsed in one call of
    numpy's C reader (correctly rounded, like ``float``); only a file it refuses goes
    through the per-row reader, which names the row and column at fault.
    """
    path = Path(path)
    header, body = _read_text(path)
    cols = [header.index(c) for c in PROTOCOL_COLUMNS]
    data = _parse_fast(body, cols)
    if data is None:  # refused, or a non-finite value: the per-row reader says where
        data = _parse_rows(path, body, cols)
    return _protocol(path, data)


def read_protocol(path: str | Path) -> Protocol:
    """Read a protocol CSV, or a Parquet file (``*.parquet``, needs pyarrow) with the same
    columns; the same checks either way."""
    path = Path(path)
    if path.suffix != ".parquet":
        return read_protocol_csv(path)
    pq = _pyarrow_parquet(path)
    try:
        table = pq.read_table(path)
    except OSError as exc:
        raise ProtocolError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except Exception as exc:  # pyarrow's ArrowInvalid for a file that is not Parquet
        raise ProtocolError(f"{path}: not a Parquet file: "
                            f"{str(exc).splitlines()[0] if str(exc) else exc!r}") from None
    missing = [c for c in PROTOCOL_COLUMNS if c not in table.column_names]
    if missing:
        raise ProtocolError(f"{path}: missing column(s) {', '.join(missing)} (it has "
                            f"{','.join(table.column_names)})")
    try:
        data = np.column_stack([table.column(c).to_numpy().astype(np.float64)
                                for c in PROTOCOL_COLUMNS])
    except (TypeError, ValueError) as exc:
        raise ProtocolError(f"{path}: a protocol column is not numeric: {exc}") from None
    bad = ~np.isfinite(data)
    if bad.any():
        k, c = map(int, np.argwhere(bad)[0])
        raise ProtocolError(f"{path}: row {k}: column {PROTOCOL_COLUMNS[c]}={data[k, c]!r} "
                            f"is not finite")
    return _protocol(path, data.reshape(-1, 3))


def _pyarrow_parquet(path: Path):
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise ProtocolError(f"{path}: Parquet needs pyarrow (pip install pyarrow, or the "
                            f"xbridge_ros[parquet] extra)") from None
    return pq


def _protocol(path: Path, data: np.ndarray) -> Protocol:
    """Validate the (n, 3) columns t, f_act, cmd_length of a protocol."""
    if len(data) < 2:
        raise ProtocolError(
            f"{path}: need at least 2 rows to define the time step, found {len(data)}")
    t = data[:, 0]
    diffs = np.diff(t)
    dt = float(f"{(t[-1] - t[0]) / (len(t) - 1):.12g}")
    if not dt > 0:
        raise ProtocolError(f"{path}: time column must increase (t[0]={t[0]!r}, t[-1]={t[-1]!r})")
    bad = np.abs(diffs - dt) > UNIFORM_TIME_RTOL * dt
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ProtocolError(
            f"{path}: non-uniform time step at row {k + 3}: t goes from {t[k]!r} to "
            f"{t[k + 1]!r} s, the step is {dt!r} s")
    fa = np.ascontiguousarray(data[:, 1])
    out_of_range = (fa < 0) | (fa > 1)
    if np.any(out_of_range):
        k = int(np.argmax(out_of_range))
        raise ProtocolError(f"{path}: row {k + 2}: f_act={fa[k]!r} is outside [0, 1]")
    cmd = np.ascontiguousarray(data[:, 2])
    if np.any(cmd <= 0):
        k = int(np.argmax(cmd <= 0))
        raise ProtocolError(f"{path}: row {k + 2}: cmd_length={cmd[k]!r} nm must be > 0")
    return Protocol(t=np.ascontiguousarray(t), f_act=fa, cmd_length=cmd, dt_s=dt)


def _read_text(path: Path) -> tuple[list[str], str]:
    """The header cells and the text after the header line of a protocol CSV."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ProtocolError(f"{path}: cannot open: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8-sig")  # a UTF-8 byte-order mark (Excel) is not data
    except UnicodeDecodeError as exc:
        raise ProtocolError(
            f"{path}: not a text CSV (byte {exc.start} is 0x{raw[exc.start]:02x}, not UTF-8); "
            f"expected a header {','.join(PROTOCOL_COLUMNS)}") from None
    if "\0" in text:
        raise ProtocolError(f"{path}: not a text CSV (it holds NUL bytes); expected a header "
                            f"{','.join(PROTOCOL_COLUMNS)}")
    first, _, body = text.partition("\n")
    header = next(csv.reader([first]), None)
    if not text or header is None:
        raise ProtocolError(
            f"{path}: empty file, expected a header {','.join(PROTOCOL_COLUMNS)}")
    header = [h.strip() for h in header]
    missing = [c for c in PROTOCOL_COLUMNS if c not in header]
    if missing:
        raise ProtocolError(
            f"{path}: missing column(s) {', '.join(missing)} (header has {','.join(header)})")
    return header, body


def _parse_fast(body: str, cols: list[int]) -> np.ndarray | None:
    """The protocol columns as an (n, 3) array, or None if numpy's reader refuses the
    text or a value is not finite (then :func:`_parse_rows` finds the row)."""
    if not body.strip():
        return np.empty((0, 3))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data" and kin
            data = np.loadtxt(io.StringIO(body), delimiter=",", usecols=cols, ndmin=2,
                              dtype=np.float64, comments=None, quotechar='"')
    except ValueError:
        return None
    if data.shape[1] != len(cols) or not np.isfinite(data).all():
        return None
    return data


def _parse_rows(path: Path, body: str, cols: list[int]) -> np.ndarray:
    """The per-row reader: the same values, or ProtocolError naming the row and column."""
    rows = []
    for lineno, row in enumerate(csv.reader(io.StringIO(body, newline="")), start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        values = []
        for name, ci in zip(PROTOCOL_COLUMNS, cols):
            try:
                v = float(row[ci])
            except (IndexError, ValueError):
                cell = row[ci] if ci < len(row) else ""
                raise ProtocolError(
                    f"{path}: row {lineno}: column {name} holds {cell!r}, not a number"
                ) from None
            if not math.isfinite(v):
                raise ProtocolError(f"{path}: row {lineno}: column {name}={v!r} is not finite")
            values.append(v)
        rows.append(values)
    return np.array(rows, dtype=np.float64).reshape(len(rows), len(cols))


def write_protocol_csv(path: str | Path, t, f_act, cmd_length) -> None:
    """Write a protocol CSV with columns t (s), f_act, cmd_length (nm)."""
    _write_columns(path, PROTOCOL_COLUMNS, [t, f_act, cmd_length])


def write_result(path: str | Path, t, result: dict[str, np.ndarray]) -> None:
    """Write simulation output as CSV (:func:`write_result_csv`), or as Parquet for a
    ``*.parquet`` path (needs pyarrow; float64 columns, slack as uint8; about 50x faster
    to write than CSV and exact by construction)."""
    path = Path(path)
    if path.suffix != ".parquet":
        write_result_csv(path, t, result)
        return
    pq = _pyarrow_parquet(path)
    import pyarrow as pa

    names = list(OUTPUT_COLUMNS)
    cols = {"t": np.asarray(t, dtype=np.float64)}
    for n in names:
        cols[n] = (np.asarray(result[n]).astype(np.uint8) if n == "slack"
                   else np.asarray(result[n], dtype=np.float64))
    pq.write_table(pa.table(cols), path)


def write_result_csv(path: str | Path, t, result: dict[str, np.ndarray]) -> None:
    """Write simulation output: t (s) then the :data:`OUTPUT_COLUMNS` (slack as 0/1).

    Floats are written with repr, so they read back bit-identically.
    """
    names = list(OUTPUT_COLUMNS)
    _write_columns(path, ["t", *names], [t] + [result[n] for n in names],
                   ints={names.index("slack") + 1})


def _write_columns(path: str | Path, header, columns, ints: set[int] = frozenset()) -> None:
    """Write equal-length columns as CSV: floats by ``repr`` (the shortest text that
    reads back to the same double), the columns in ``ints`` as integers. Formatted by
    column with C-level ``map``/``join`` instead of a csv.writer call per row."""
    cells = []
    for i, col in enumerate(columns):
        arr = np.asarray(col)
        if i in ints:
            cells.append(map(str, arr.astype(np.int64).tolist()))
        else:
            cells.append(map(float.__repr__, arr.astype(np.float64).tolist()))
    with Path(path).open("w", newline="") as handle:
        handle.write(",".join(header) + "\r\n")
        rows = map(",".join, zip(*cells))
        while chunk := list(itertools.islice(rows, 65536)):
            handle.write("\r\n".join(chunk))
            handle.write("\r\n")
