"""Benchmark of :class:`xbridge_ros.recording.RecordingWriter` (a script, not a test).

Writes ``--ticks`` ticks of the five topics muscle_node records (force, length,
bound_fraction, slack, state) into one MCAP file with flushes disabled, then times, in
this process:

* ``write_many`` (one call per tick, the node's path), in us per message;
* ``write`` (one call per message), in us per message;
* ``encode_float64`` (the CDR encoding of one Float64), in ns per call (best of 3);
* ``flush`` of the resulting big chunk (``2 * ticks`` ms of messages) and of a 0.5 s
  chunk (what the default ``flush_interval_s = 0.5`` writes at 1 kHz), in ms.

Each run is made twice: with the writer's fast message path
(:mod:`xbridge_ros.recording.fast_mcap`) and, as the baseline in the same process, with
mcap's own ``Writer.add_message``; the ratios are printed. The file is read back and its
message count checked, so a broken writer cannot report a fast figure. Prints one line
per figure.

Usage: ``source scripts/env.sh; python benchmarks/bench_recording.py [--ticks 4000]
[--repeat 3]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from xbridge_ros import recording
from xbridge_ros.recording import BOOL, FLOAT64, FLOAT64_MULTI_ARRAY, RecordingWriter
from xbridge_ros.recording import writer as writer_module

T0_NS = 1_700_000_000_000_000_000  # an epoch-like start time, ns
DT_NS = 1_000_000  # 1 kHz tick, ns
TOPICS = {
    "/muscle/force": FLOAT64,
    "/muscle/length": FLOAT64,
    "/muscle/bound_fraction": FLOAT64,
    "/muscle/slack": BOOL,
    "/muscle/state": FLOAT64_MULTI_ARRAY,
}


def tick_values(i: int) -> dict[str, object]:
    """Message values of tick ``i`` (force N, length nm, fraction, slack flag, state)."""
    return {
        "/muscle/force": 0.25 * i - 3.0,
        "/muscle/length": 1.0 + 1e-3 * i,
        "/muscle/bound_fraction": (i % 97) / 97.0,
        "/muscle/slack": i % 3 == 0,
        "/muscle/state": tuple(float(i + k) / 7.0 for k in range(i % 4)),
    }


def per_call_s(fn, n: int = 20000) -> float:
    """Mean wall time of one call of ``fn`` over ``n`` calls, in s."""
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n


def run_once(directory: Path, n_ticks: int) -> dict[str, float]:
    """One measurement in ``directory``; figures in s (per message or per flush)."""
    per_tick = len(TOPICS)
    values = [tick_values(i) for i in range(2 * n_ticks + 500)]
    writer = RecordingWriter(directory / "RUN", TOPICS, flush_interval_s=3600)
    start = time.perf_counter()
    for i in range(n_ticks):
        writer.write_many(T0_NS + i * DT_NS, values[i])
    many = (time.perf_counter() - start) / (per_tick * n_ticks)
    start = time.perf_counter()
    for i in range(n_ticks, 2 * n_ticks):
        for topic, value in values[i].items():
            writer.write(topic, T0_NS + i * DT_NS, value)
    single = (time.perf_counter() - start) / (per_tick * n_ticks)
    start = time.perf_counter()
    writer.flush()  # 2 * n_ticks ms of messages in one chunk
    flush_big = time.perf_counter() - start
    for i in range(2 * n_ticks, 2 * n_ticks + 500):
        writer.write_many(T0_NS + i * DT_NS, values[i])
    start = time.perf_counter()
    writer.flush()  # 0.5 s of messages: the chunk a default interval flush writes
    flush_05 = time.perf_counter() - start
    writer.close()
    count = recording.read_recording(directory / "RUN").message_count
    expected = per_tick * (2 * n_ticks + 500)
    if count != expected:
        raise SystemExit(f"read back {count} messages, wrote {expected}: writer is broken")
    return {"many": many, "single": single, "flush_big": flush_big, "flush_05": flush_05}


def main() -> None:
    """Parse arguments, run the measurements, print the best of ``--repeat`` runs."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=4000, help="ticks per write phase")
    ap.add_argument("--repeat", type=int, default=3, help="runs; the best is printed")
    args = ap.parse_args()
    fast_adder = writer_module.message_adder
    paths = {"fast path": fast_adder, "baseline": lambda w: w.add_message}
    best = {}
    for name, adder in paths.items():
        writer_module.message_adder = adder
        runs = []
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as tmp:
                runs.append(run_once(Path(tmp), args.ticks))
        best[name] = {k: min(r[k] for r in runs) for k in runs[0]}
    writer_module.message_adder = fast_adder
    encode = min(per_call_s(lambda: recording.encode_float64(1.25)) for _ in range(3))
    big_s = 2 * args.ticks * DT_NS / 1e9
    print(f"recording cost, best of {args.repeat} ({len(TOPICS)} topics, {args.ticks} ticks "
          "per phase); fast path, baseline (mcap's add_message), ratio:")
    f, b = best["fast path"], best["baseline"]
    for key, label, scale, unit in (("many", "write_many", 1e6, "us/message"),
                                    ("single", "write", 1e6, "us/message"),
                                    ("flush_05", "flush 0.5 s", 1e3, "ms/chunk"),
                                    ("flush_big", f"flush {big_s:.0f} s", 1e3, "ms/chunk")):
        print(f"  {label:<14} {f[key] * scale:8.2f} {b[key] * scale:8.2f} {unit}  "
              f"ratio {f[key] / b[key]:.2f}")
    print(f"  encode_float64 {encode * 1e9:8.0f} ns/call")


if __name__ == "__main__":
    main()
