"""Benchmark of the offline CLI's CSV reading and writing (a script, not a test).

Times, in this process, on an N-step protocol (default 200 000): reading it with
:func:`xbridge_ros.core.protocol_io.read_protocol_csv` and writing a result with
:func:`~xbridge_ros.core.protocol_io.write_result_csv`, against a baseline that does the
same per row with the csv module (the implementation before issue 17), and the whole
``xbridge simulate`` as a subprocess. Prints us per row and the ratios. Checks that both
paths give bit-identical values.

Usage: ``source scripts/env.sh; python benchmarks/bench_protocol_io.py [--rows 200000]``
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from xbridge_ros.core.protocol_io import read_protocol_csv, write_protocol_csv, write_result_csv
from xbridge_ros.core.simulate import OUTPUT_COLUMNS


def baseline_read(path: Path) -> np.ndarray:
    with path.open(newline="") as handle:
        reader = csv.reader(handle)
        header = [h.strip() for h in next(reader)]
        cols = [header.index(c) for c in ("t", "f_act", "cmd_length")]
        return np.array([[float(row[c]) for c in cols] for row in reader if row])


def baseline_write(path: Path, t, result) -> None:
    names = list(OUTPUT_COLUMNS)
    with path.open("w", newline="") as handle:
        w = csv.writer(handle)
        w.writerow(["t", *names])
        cols = [np.asarray(t)] + [np.asarray(result[n]) for n in names]
        for k in range(len(cols[0])):
            row = [repr(float(cols[0][k]))]
            for n, c in zip(names, cols[1:]):
                row.append(str(int(c[k])) if n == "slack" else repr(float(c[k])))
            w.writerow(row)


def best(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=200_000)
    n = ap.parse_args().rows
    rng = np.random.default_rng(0)
    t = np.arange(n) * 1e-3
    fa = rng.random(n)
    L = 1100.0 + 100.0 * rng.random(n)
    res = {k: rng.standard_normal(n) * 1e5 for k in OUTPUT_COLUMNS}
    res["slack"] = rng.random(n) < 0.1
    with tempfile.TemporaryDirectory() as tmp:
        proto = Path(tmp) / "p.csv"
        write_protocol_csv(proto, t, fa, L)
        p = read_protocol_csv(proto)
        assert np.array_equal(p.f_act, fa) and np.array_equal(p.cmd_length, L)
        assert np.array_equal(baseline_read(proto)[:, 2], p.cmd_length)
        out_new, out_old = Path(tmp) / "a.csv", Path(tmp) / "b.csv"
        r_new = r_old = w_new = w_old = float("inf")
        for _ in range(3):  # alternated, best of 3: fairer on a shared machine
            r_new = min(r_new, best(lambda: read_protocol_csv(proto), 1))
            r_old = min(r_old, best(lambda: baseline_read(proto), 1))
            w_new = min(w_new, best(lambda: write_result_csv(out_new, t, res), 1))
            w_old = min(w_old, best(lambda: baseline_write(out_old, t, res), 1))
        assert out_new.read_bytes() == out_old.read_bytes()
        print(f"{n} rows (3 columns in, 10 out); best of 3")
        print(f"read   per-row csv {r_old / n * 1e6:6.2f} us/row   vectorised "
              f"{r_new / n * 1e6:6.2f} us/row   x{r_old / r_new:.1f}")
        print(f"write  per-row csv {w_old / n * 1e6:6.2f} us/row   vectorised "
              f"{w_new / n * 1e6:6.2f} us/row   x{w_old / w_new:.1f}")
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq

            from xbridge_ros.core.protocol_io import read_protocol, write_result
        except ImportError:
            print("parquet: pyarrow is not installed")
        else:
            pp = Path(tmp) / "p.parquet"
            pq.write_table(pa.table({"t": t, "f_act": fa, "cmd_length": L}), pp)
            rp = best(lambda: read_protocol(pp))
            wp = best(lambda: write_result(Path(tmp) / "o.parquet", t, res))
            print(f"parquet read {rp / n * 1e6:6.2f} us/row (x{r_old / rp:.0f} vs per-row csv)"
                  f"   write {wp / n * 1e6:6.2f} us/row (x{w_old / wp:.0f})")
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "xbridge_ros.cli.main", "simulate", str(proto),
                        "-o", str(Path(tmp) / "o.csv")], check=True, capture_output=True)
        wall = time.perf_counter() - t0
        print(f"xbridge simulate, whole process (imports, numba load, model): {wall:.2f} s "
              f"= {wall / n * 1e6:.2f} us/row")


if __name__ == "__main__":
    main()
