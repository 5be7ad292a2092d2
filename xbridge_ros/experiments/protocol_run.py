"""Running a protocol: every variant as one batch, its readouts, a progress bar (ROS-free).

:func:`run_protocol` expands a :class:`~xbridge_ros.core.protocols.ProtocolSpec`, runs
all its variants as one :class:`~xbridge_ros.core.model.HalfSarcomereBatch` and
evaluates the protocol's readouts into a :class:`Run`, which the analyses
(:mod:`.thesis_analyses`), figures (:mod:`.thesis_figures`) and files
(:mod:`.thesis`) of an experiment read. Units as in :mod:`.thesis`.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any, TextIO

import numpy as np

from ..core.model import HalfSarcomereBatch
from ..core.protocols import Expansion, ProtocolSpec, expand
from ..core.simulate import simulate

#: Steps simulated between progress-bar updates.
CHUNK_STEPS = 250


# --------------------------------------------------------------------- progress
class Progress:
    """A dependency-free progress bar on stderr, shown once a task has run for 1 s.

    On a terminal it redraws one line; otherwise it prints a line at each
    quarter. ``update(done)`` takes the number of units done so far.
    """

    def __init__(self, total: int, label: str, stream: TextIO | None = None,
                 min_seconds: float = 1.0, enabled: bool = True) -> None:
        self.total = max(1, int(total))
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.min_seconds = min_seconds
        self.enabled = enabled
        self.start = time.perf_counter()
        self.shown = False
        self._last_quarter = -1
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def update(self, done: int) -> None:
        """Report progress (units done so far)."""
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        if elapsed < self.min_seconds:
            return
        frac = min(1.0, done / self.total)
        if self._tty:
            width = 30
            filled = int(round(frac * width))
            eta = elapsed / frac - elapsed if frac > 0 else float("nan")
            self.stream.write(f"\r{self.label:<22} [{'#' * filled}{'.' * (width - filled)}] "
                              f"{100 * frac:5.1f}% {elapsed:6.1f} s (eta {eta:5.1f} s)")
            self.stream.flush()
            self.shown = True
        else:
            quarter = int(frac * 4)
            if quarter > self._last_quarter:
                self._last_quarter = quarter
                self.stream.write(f"{self.label}: {100 * frac:.0f}% ({elapsed:.1f} s)\n")
                self.stream.flush()
                self.shown = True

    def close(self) -> float:
        """Finish the bar; returns the elapsed wall time, s."""
        elapsed = time.perf_counter() - self.start
        if self.enabled and self.shown and self._tty:
            self.update(self.total)
            self.stream.write("\n")
            self.stream.flush()
        return elapsed


# ------------------------------------------------------------------------ runs
@dataclass
class Run:
    """A protocol run: its expansion, every output series (T, N) and its readouts (N,)."""

    spec: ProtocolSpec
    expansion: Expansion
    outputs: dict[str, np.ndarray]
    readouts: dict[str, np.ndarray]
    wall_s: float
    summary: dict[str, Any] = field(default_factory=dict)


def run_protocol(spec: ProtocolSpec, progress: bool = True, scale: float = 1.0,
                 stream: TextIO | None = None) -> Run:
    """Run every variant of a protocol as one batch and evaluate its readouts.

    Steps through the public :class:`HalfSarcomereBatch` API (via
    :func:`simulate` in chunks of :data:`CHUNK_STEPS`, for the progress bar).
    """
    e = expand(spec, scale=scale)
    t_start = time.perf_counter()
    model = HalfSarcomereBatch(e.params, initial_length_nm=e.initial_length_nm)
    T = e.f_act.shape[0]
    bar = Progress(T, spec.name, stream=stream, enabled=progress)
    parts: list[dict[str, np.ndarray]] = []
    for k in range(0, T, CHUNK_STEPS):
        parts.append(simulate(None, e.dt_s, e.f_act[k:k + CHUNK_STEPS],
                              e.cmd_length[k:k + CHUNK_STEPS], model=model))
        bar.update(min(T, k + CHUNK_STEPS))
    bar.close()
    outputs = {key: np.concatenate([p[key] for p in parts]) for key in parts[0] if key != "t"}
    outputs["t"] = e.t.copy()
    run = Run(spec=spec, expansion=e, outputs=outputs, readouts={},
              wall_s=time.perf_counter() - t_start)
    run.readouts = evaluate_readouts(e, outputs)
    return run


def evaluate_readouts(e: Expansion, outputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Each readout of the protocol, one value per variant (units of its quantity)."""
    out: dict[str, np.ndarray] = {}
    for r in e.spec.readouts:
        series = np.asarray(outputs[r.quantity], dtype=np.float64)
        vals = np.empty(e.n_variants)
        for i in range(e.n_variants):
            if r.reduce == "value":
                vals[i] = series[e.row_at(i, r.segment, r.at), i]
            else:
                s = e.span(i, r.segment)
                seg = series[s.start:s.stop, i]
                vals[i] = {"max": np.max, "min": np.min, "mean": np.mean}[r.reduce](seg) \
                    if seg.size else np.nan
        out[r.name] = vals
    return out


def sweep_array(run: Run, name: str) -> np.ndarray:
    """The value of sweep parameter ``name`` in each variant of ``run``, (N,)."""
    return np.array([v[name] for v in run.expansion.values])
