"""The thesis's experiments, run from their protocol files: CSV, JSON summary and figures.

ROS-free. Each experiment of :data:`EXPERIMENTS` is a protocol in
``config/protocols`` (see :mod:`xbridge_ros.core.protocols`) whose ``analysis``
key names one of the analyses (:data:`ANALYSES`). :func:`run_experiment` expands the protocol,
runs every variant as one batch (:func:`run_protocol`), evaluates the protocol's
readouts, computes the summary figures a reader checks against the thesis, and
writes into the output directory:

* ``NAME.csv`` -- one row per variant: sweep values and readouts (units in the
  column names);
* ``NAME_traces.csv`` -- the time series in long format (variant, t_s, cmd_length_nm,
  hs_length_nm, force_N_per_m2, force_active_N_per_m2, f_bound, slack), decimated as
  its comment header says;
* ``NAME.png`` -- the figure, in the manner of the thesis's Figures 1 to 6;

and :func:`run_all` adds ``summary.json`` (every experiment's summary). Units:
lengths nm, time s, force N m^-2 (stress), velocities L0/s (positive =
shortening, as in the thesis) or nm/s where named.

This module is the experiments' entry and their files; the rest lives by concern and is
importable from here as before: running a protocol (:mod:`.protocol_run`: :class:`Run`,
:func:`run_protocol`, :class:`Progress`), the analyses (:mod:`.thesis_analyses`:
``analyze_*``, :data:`ANALYSES`) and the figures (:mod:`.thesis_figures`: ``plot_*``,
:data:`PLOTS`).
"""

from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..core.protocols import load_protocol
from .protocol_run import CHUNK_STEPS, Progress, Run, evaluate_readouts, run_protocol
from .thesis_analyses import (
    ANALYSES,
    L0_NM,
    analyze_force_length,
    analyze_force_velocity,
    analyze_generic,
    analyze_history,
    analyze_ramp_hold,
    analyze_small_steps,
)
from .thesis_figures import (
    PLOTS,
    plot_force_length,
    plot_force_velocity,
    plot_generic,
    plot_history,
    plot_ramp_hold,
    plot_small_steps,
)

__all__ = [
    "ANALYSES", "CHUNK_STEPS", "EXPERIMENTS", "L0_NM", "PLOTS", "TRACE_MAX_SAMPLES",
    "TRACE_MAX_VARIANTS", "Progress", "Run", "analyze_force_length",
    "analyze_force_velocity", "analyze_generic", "analyze_history", "analyze_ramp_hold",
    "analyze_small_steps", "evaluate_readouts", "plot_force_length", "plot_force_velocity",
    "plot_generic", "plot_history", "plot_ramp_hold", "plot_small_steps", "run_all",
    "run_experiment", "run_protocol", "write_readouts_csv", "write_traces_csv",
]

#: The thesis experiments, in the order ``xbridge experiment all`` runs them.
EXPERIMENTS = ("force_length", "force_velocity", "ramp_hold_velocity", "ramp_hold_length",
               "small_steps", "history")
#: Largest number of time samples per variant written to a traces CSV.
TRACE_MAX_SAMPLES = 400
#: Largest number of variants written to a traces CSV.
TRACE_MAX_VARIANTS = 24


# ---------------------------------------------------------------------- files
def _columns(run: Run) -> dict[str, str]:
    units = {"force": "N_per_m2", "force_active": "N_per_m2", "force_passive": "N_per_m2",
             "hs_length": "nm", "cmd_length": "nm", "f_bound": "fraction",
             "f_overlap": "fraction", "f_act": "fraction", "slack": "0_1"}
    return {r.name: f"{r.name}_{units[r.quantity]}" for r in run.spec.readouts}


def write_readouts_csv(run: Run, path: Path) -> None:
    """One row per variant: index, label, sweep values, readouts (units in names)."""
    cols = _columns(run)
    sweep = list(run.spec.sweep_names)
    with path.open("w", newline="") as h:
        h.write(f"# {run.spec.name}: {run.spec.title}\n")
        for r in run.spec.readouts:
            h.write(f"# {cols[r.name]}: {r.description}\n")
        w = csv.writer(h)
        w.writerow(["variant", "label", *sweep, *cols.values()])
        for i in range(run.expansion.n_variants):
            w.writerow([i, run.expansion.labels[i],
                        *[repr(run.expansion.values[i][s]) for s in sweep],
                        *[repr(float(run.readouts[n][i])) for n in cols]])


def write_traces_csv(run: Run, path: Path) -> None:
    """Time series in long format, decimated to keep the file small (see its header)."""
    e = run.expansion
    T = e.f_act.shape[0]
    every = max(1, math.ceil(T / TRACE_MAX_SAMPLES))
    variants = np.unique(np.linspace(0, e.n_variants - 1,
                                     min(e.n_variants, TRACE_MAX_VARIANTS)).round().astype(int))
    rows = np.arange(every - 1, T, every)
    o = run.outputs
    with path.open("w", newline="") as h:
        h.write(f"# {run.spec.name}: every {every} step(s) of dt = {e.dt_s:g} s, variants "
                f"{', '.join(map(str, variants))} of {e.n_variants}; t = 0 at "
                f"{e.t0_s:g} s of protocol time\n")
        w = csv.writer(h)
        w.writerow(["variant", "t_s", "cmd_length_nm", "hs_length_nm", "force_N_per_m2",
                    "force_active_N_per_m2", "f_bound", "slack"])
        for i in variants:
            for k in rows:
                w.writerow([int(i), f"{e.t[k]:.6g}", f"{o['cmd_length'][k, i]:.6g}",
                            f"{o['hs_length'][k, i]:.6g}", f"{o['force'][k, i]:.6g}",
                            f"{o['force_active'][k, i]:.6g}", f"{o['f_bound'][k, i]:.6g}",
                            int(o["slack"][k, i])])


# ----------------------------------------------------------------------- entry
def run_experiment(name: str, out_dir: str | Path | None = None, quick: bool = False,
                   progress: bool = True, stream: TextIO | None = None) -> Run:
    """Run one experiment (a protocol name or path); write its CSVs and PNG if out_dir.

    Returns the :class:`Run` with ``summary`` filled in (the analysis named by
    the protocol's ``analysis`` key, or the raw readouts).
    """
    spec = load_protocol(name, quick=quick)
    run = run_protocol(spec, progress=progress, stream=stream)
    analysis = ANALYSES.get(spec.analysis or "", analyze_generic)
    run.summary = analysis(run)
    run.summary["wall_s"] = run.wall_s
    run.summary["variants"] = run.expansion.n_variants
    run.summary["quick"] = quick
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        write_readouts_csv(run, out / f"{spec.name}.csv")
        write_traces_csv(run, out / f"{spec.name}_traces.csv")
        PLOTS.get(spec.analysis or "", plot_generic)(run, out / f"{spec.name}.png")
    return run


def run_all(out_dir: str | Path, names: tuple[str, ...] = EXPERIMENTS, quick: bool = False,
            progress: bool = True, stream: TextIO | None = None) -> dict[str, Any]:
    """Run several experiments, write their files and ``summary.json``; return the summary."""
    t0 = time.perf_counter()
    summary: dict[str, Any] = {}
    for name in names:
        run = run_experiment(name, out_dir, quick=quick, progress=progress, stream=stream)
        summary[run.spec.name] = run.summary
    summary["_meta"] = {"experiments": [k for k in summary], "quick": quick,
                        "wall_s": time.perf_counter() - t0,
                        "units": "lengths nm, force N m^-2, time s, velocity L0/s "
                                 "(+ = shortening) unless named"}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "summary.json"
    merged: dict[str, Any] = {}
    if path.is_file() and tuple(names) != EXPERIMENTS:
        # running some experiments updates their entries of an existing summary
        try:
            merged = json.loads(path.read_text())
        except (OSError, ValueError):
            merged = {}
    merged.update(summary)
    path.write_text(json.dumps(_jsonable(merged), indent=2) + "\n")
    return summary


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        f = float(x)
        return f if math.isfinite(f) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x
