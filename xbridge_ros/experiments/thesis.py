"""The thesis's experiments, run from their protocol files: CSV, JSON summary and figures.

ROS-free. Each experiment of :data:`EXPERIMENTS` is a protocol in
``config/protocols`` (see :mod:`xbridge_ros.core.protocols`) whose ``analysis``
key names one of the analyses here. :func:`run_experiment` expands the protocol,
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
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..core.hill import HillMuscle
from ..core.model import HalfSarcomereBatch
from ..core.protocols import Expansion, ProtocolSpec, expand, load_protocol
from ..core.simulate import simulate

#: The thesis experiments, in the order ``xbridge experiment all`` runs them.
EXPERIMENTS = ("force_length", "force_velocity", "ramp_hold_velocity", "ramp_hold_length",
               "small_steps", "history")
#: The optimal half-sarcomere length of the thesis filaments, nm.
L0_NM = 1160.0
#: Steps simulated between progress-bar updates.
CHUNK_STEPS = 250
#: Largest number of time samples per variant written to a traces CSV.
TRACE_MAX_SAMPLES = 400
#: Largest number of variants written to a traces CSV.
TRACE_MAX_VARIANTS = 24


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


def _sweep_array(run: Run, name: str) -> np.ndarray:
    return np.array([v[name] for v in run.expansion.values])


# ------------------------------------------------------------------- analyses
def _line_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    slope, intercept = np.polyfit(x, y, 1)
    return float(slope), float(intercept)


def analyze_force_length(run: Run) -> dict[str, Any]:
    """Zero crossings, plateau, limb slopes, activation scaling and force at L0."""
    L = _sweep_array(run, "length_nm")
    fa = _sweep_array(run, "f_act")
    F = run.readouts["force"]
    out: dict[str, Any] = {"lengths_nm": int(np.unique(L).size)}
    per: dict[str, Any] = {}
    for a in sorted(set(fa), reverse=True):
        sel = fa == a
        order = np.argsort(L[sel])
        x, y = L[sel][order], F[sel][order]
        fb = run.readouts["f_bound"][sel][order]
        ymax = float(y.max())
        zero = y <= 1e-9 * ymax
        below = x < L0_NM
        above = x > L0_NM
        plateau = x[y >= (1 - 1e-3) * ymax]
        asc = (x < 1120) & (y > 0.02 * ymax) & (y < 0.98 * ymax)
        desc = (x > 1200) & (y > 0.02 * ymax) & (y < 0.98 * ymax)
        s_asc, c_asc = _line_fit(x[asc], y[asc])
        s_desc, c_desc = _line_fit(x[desc], y[desc])
        i0 = int(np.argmin(np.abs(x - L0_NM)))
        per[f"{a:g}"] = {
            "max_force_N_per_m2": ymax,
            "force_at_L0_N_per_m2": float(y[i0]),
            "f_bound_at_L0": float(fb[i0]),
            "L0_nm": float(x[i0]),
            "last_zero_force_length_below_L0_nm": float(x[below & zero].max()),
            "first_nonzero_force_length_below_L0_nm": float(x[below & ~zero].min()),
            "first_zero_force_length_above_L0_nm": float(x[above & zero].min()),
            "last_nonzero_force_length_above_L0_nm": float(x[above & ~zero].max()),
            "ascending_zero_crossing_nm": -c_asc / s_asc,
            "descending_zero_crossing_nm": -c_desc / s_desc,
            "plateau_nm": [float(plateau.min()), float(plateau.max())],
            "ascending_slope_N_per_m2_per_nm": s_asc,
            "descending_slope_N_per_m2_per_nm": s_desc,
            "ascending_over_descending_slope": s_asc / -s_desc,
            "max_settling_change_fraction": float(
                np.max(np.abs(y - run.readouts["force_half"][sel][order])) / ymax),
        }
    out["by_activation"] = per
    if "1" in per and "0.5" in per:
        x1 = np.sort(L[fa == 1.0])
        y1 = F[fa == 1.0][np.argsort(L[fa == 1.0])]
        y5 = F[fa == 0.5][np.argsort(L[fa == 0.5])]
        x5 = np.sort(L[fa == 0.5])
        if np.array_equal(x1, x5):
            ok = y1 > 0.01 * y1.max()
            ratio = y5[ok] / y1[ok]
            out["activation_half_over_full"] = {
                "min": float(ratio.min()), "max": float(ratio.max()),
                "mean": float(ratio.mean())}
    hill = HillMuscle()
    out["hill"] = {
        "force_at_L0_N_per_m2": float(hill.force_length_curve(L0_NM, 1.0)),
        "force_at_620nm_fraction": float(hill.active_force_length(620.0)),
        "force_at_1935nm_fraction": float(hill.active_force_length(1935.0)),
    }
    return out


def _vmax(v: np.ndarray, F: np.ndarray, slack: np.ndarray) -> float:
    """Shortening velocity (L0/s) at which total force first reaches zero (interpolated).

    Beyond it the half-sarcomere is slack and total force is clamped at zero,
    so the crossing is extrapolated from the last two points with force > 0
    and kept within the interval to the first zero-force point.
    """
    order = np.argsort(v)
    v, F, slack = v[order], F[order], slack[order]
    zero = (F <= 1e-6 * np.abs(F).max()) | (slack > 0)
    zero &= v > 0
    if not np.any(zero):
        return math.nan
    j = int(np.argmax(zero))
    if j < 2:
        return float(v[j])
    (v1, v2), (f1, f2) = v[j - 2:j], F[j - 2:j]
    est = v2 - f2 * (v2 - v1) / (f2 - f1) if f2 != f1 else v2
    return float(min(max(est, v2), v[j]))


def _bridge_zero_velocity(v: np.ndarray, Fa: np.ndarray) -> float:
    """The shortening velocity (L0/s) where bridge force first falls to zero, by linear
    interpolation between the sweep's velocities (nan if it never does)."""
    order = np.argsort(v)
    v, Fa = v[order], Fa[order]
    for j in range(1, len(v)):
        if v[j] > 0 and Fa[j - 1] > 0 >= Fa[j]:
            return float(v[j - 1] + Fa[j - 1] * (v[j] - v[j - 1]) / (Fa[j - 1] - Fa[j]))
    return float("nan")


def analyze_force_velocity(run: Run) -> dict[str, Any]:
    """Maximum lengthening force and maximum shortening velocity at each activation.

    ``max_shortening_velocity`` is where *total* force (bridges plus the constant offset P)
    falls to zero, the thesis's definition; ``bridge_zero_velocity`` is where bridge force
    alone does. Bridge force is proportional to activation in this model, so the latter is
    the same at every activation and the shift of the former with activation comes from P.
    Both are read 25 ms into 50 ms ramps: transients of bridge elasticity that scale as
    1 / ramp duration (``ramp_zero_crossing_velocity_L0_per_s`` names the first for what it
    is). ``steady_state_max_shortening_velocity_L0_per_s`` is the unloaded steady-state
    speed (long ramps until the bound distribution is steady, offset removed; the same at
    every activation; :func:`xbridge_ros.experiments.steady_state.steady_state_vmax_L0_per_s`).
    """
    from .steady_state import steady_state_vmax_L0_per_s

    v = _sweep_array(run, "v_L0_per_s")
    fa = _sweep_array(run, "f_act")
    F = run.readouts["force"]
    Fa = run.readouts["force_active"]
    slack = run.readouts["slack"]
    offset = float(run.expansion.params[0].passive_offset_N_per_m2)
    hill = HillMuscle()
    per: dict[str, Any] = {}
    for a in sorted(set(fa), reverse=True):
        s = fa == a
        i0 = int(np.argmin(np.abs(v[s])))
        iso = float(F[s][i0])
        leng = v[s] < 0
        vmax = _vmax(v[s], F[s], slack[s])
        shortening = (v[s] > 0) & (v[s] < vmax)
        per[f"{a:g}"] = {
            "isometric_force_N_per_m2": iso,
            "isometric_bridge_force_N_per_m2": float(Fa[s][i0]),
            "max_lengthening_force_N_per_m2": float(F[s][leng].max()),
            "max_lengthening_force_over_isometric": float(F[s][leng].max()) / iso,
            "max_lengthening_bridge_force_over_isometric":
                float(Fa[s][leng].max()) / float(Fa[s][i0]),
            "max_shortening_velocity_L0_per_s": vmax,
            "ramp_zero_crossing_velocity_L0_per_s": vmax,
            "max_shortening_velocity_nm_per_s": vmax * L0_NM,
            "bridge_zero_velocity_L0_per_s": _bridge_zero_velocity(v[s], Fa[s]),
            "min_bridge_force_N_per_m2": float(Fa[s].min()),
            "min_total_force_N_per_m2": float(F[s].min()),
            "lengthening_above_isometric_above_shortening": bool(
                F[s][leng].min() > iso and (not np.any(shortening)
                                            or F[s][shortening].max() < iso)),
            "hill_max_shortening_velocity_L0_per_s": float(
                hill.max_shortening_velocity_L0_per_s(a, 1392.0)),
            "hill_force_at_minus_8_L0_per_s_over_isometric": float(
                hill.force_velocity(-8.0)),
        }
    p0 = run.expansion.params[0]
    steady = steady_state_vmax_L0_per_s(p0, p0.recommended_dt_s or run.expansion.dt_s)
    return {"passive_offset_N_per_m2": offset, "read_at_nm": 1392.0,
            "velocities": int(np.unique(v).size), "by_activation": per,
            "steady_state_max_shortening_velocity_L0_per_s": steady,
            "steady_state_max_shortening_velocity_nm_per_s": steady * L0_NM,
            "steady_state_method": "long ramps at L0 to a steady bound distribution, "
                                   "bridge force only (offset removed), activation 1"}


def analyze_ramp_hold(run: Run) -> dict[str, Any]:
    """Per variant: end length, peak and final force; how the traces compare."""
    e = run.expansion
    dur = _sweep_array(run, "stretch_s")
    actual = np.array([e.span(i, "stretch").n_steps * e.dt_s for i in range(e.n_variants)])
    end = run.readouts["end_length"]
    vel = (end - e.initial_length_nm) / actual
    Fa = run.outputs["force_active"]
    # do the traces coincide while every variant is still stretching (constant velocity)?
    n_common = min(e.span(i, "stretch").n_steps for i in range(e.n_variants))
    s0 = e.span(0, "stretch").start
    common = Fa[s0:s0 + n_common]
    spread = float(np.max(common.max(axis=1) - common.min(axis=1))) if n_common else 0.0
    return {
        "stretch_s": dur.tolist(), "stretch_s_actual": actual.tolist(),
        "velocity_nm_per_s": vel.tolist(), "end_length_nm": end.tolist(),
        "isometric_force_N_per_m2": float(run.readouts["force_iso"][0]),
        "peak_force_N_per_m2": run.readouts["force_peak"].tolist(),
        "force_end_of_stretch_N_per_m2": run.readouts["force_end_stretch"].tolist(),
        "final_force_N_per_m2": run.readouts["force_final"].tolist(),
        "max_spread_during_common_stretch_N_per_m2": spread,
    }


def analyze_small_steps(run: Run) -> dict[str, Any]:
    """Force drop per nm, bound fraction during the step, recovery, negative bridge force."""
    d = _sweep_array(run, "step_nm")
    r = run.readouts
    drop = r["force_before"] - r["force_after"]
    slope, _ = _line_fit(d, drop) if d.size > 1 else (float(drop[0] / d[0]), 0.0)
    p = run.expansion.params[0]
    expected = p.force_per_nm_N_per_m2 * p.compliance_factor * float(r["f_bound_before"][0])
    recovered = (r["force_final"] - r["force_after"]) / drop
    return {
        "step_nm": d.tolist(),
        "passive_offset_N_per_m2": float(p.passive_offset_N_per_m2),
        "force_before_N_per_m2": float(r["force_before"][0]),
        "force_drop_N_per_m2": drop.tolist(),
        "force_drop_per_nm_N_per_m2": float(slope),
        "force_drop_per_nm_each_N_per_m2": (drop / d).tolist(),
        "expected_drop_per_nm_N_per_m2": expected,
        "max_f_bound_change_during_step": float(
            np.max(np.abs(r["f_bound_after"] - r["f_bound_before"]))),
        "recovered_fraction_at_end": recovered.tolist(),
        "min_bridge_force_N_per_m2": float(r["force_after"].min()),
        "min_total_force_N_per_m2": float(run.outputs["force"].min()),
        "slack_after_step": bool(np.any(r["slack_any"] > 0)),
    }


def _srs_peak(f: np.ndarray) -> tuple[float, float]:
    """(initial peak force, peak excess) of a stretch's force trace (N m^-2).

    The initial peak is the largest force in the first half of the stretch; its
    excess is how far it stands above the lowest force after it in the stretch
    (0 when the force only rises: no short-range-stiffness peak).
    """
    half = max(1, f.size // 2)
    k = int(np.argmax(f[:half]))
    return float(f[k]), float(max(0.0, f[k] - f[k:].min()))


def analyze_history(run: Run) -> dict[str, Any]:
    """The short-range-stiffness peak of each stretch, against rest time."""
    e = run.expansion
    rest = _sweep_array(run, "rest_s")
    Fa = run.outputs["force_active"]
    peaks: dict[str, list[float]] = {}
    excess: dict[str, list[float]] = {}
    for seg in ("stretch1", "stretch2", "stretch3"):
        pk, ex = [], []
        for i in range(e.n_variants):
            s = e.span(i, seg)
            a, b = _srs_peak(Fa[s.start:s.stop, i])
            pk.append(a)
            ex.append(b)
        peaks[seg], excess[seg] = pk, ex
    # below a millionth of the first peak is the numerical noise of a slack (zero-force) trace
    tiny = 1e-6 * max(peaks["stretch1"])
    for seg in excess:
        excess[seg] = [x if x > tiny else 0.0 for x in excess[seg]]
        peaks[seg] = [x if x > tiny else 0.0 for x in peaks[seg]]
    order = np.argsort(rest)
    ex3 = np.array(excess["stretch3"])[order]
    pk3 = np.array(peaks["stretch3"])[order]
    return {
        "rest_s": rest[order].tolist(),
        "initial_peak_first_N_per_m2": peaks["stretch1"][0],
        "initial_peak_second_N_per_m2": peaks["stretch2"][0],
        "initial_peak_third_N_per_m2": pk3.tolist(),
        "peak_excess_first_N_per_m2": excess["stretch1"][0],
        "peak_excess_second_N_per_m2": excess["stretch2"][0],
        "peak_excess_third_N_per_m2": ex3.tolist(),
        "third_regains_monotonically": bool(np.all(np.diff(ex3) >= 0)
                                            and np.all(np.diff(pk3) >= 0)),
        "time_s_to_slack_end_after_second_release": _slack_recovery(run),
    }


def _slack_recovery(run: Run) -> float:
    e = run.expansion
    i = int(np.argmax(_sweep_array(run, "rest_s")))
    s = e.span(i, "release2")
    sl = run.outputs["slack"][s.stop:, i]
    return float(np.argmin(sl) * e.dt_s) if np.any(~sl) else math.nan


def analyze_generic(run: Run) -> dict[str, Any]:
    """The readouts of a protocol without a dedicated analysis."""
    return {"readouts": {k: v.tolist() for k, v in run.readouts.items()},
            "labels": run.expansion.labels}


ANALYSES: dict[str, Callable[[Run], dict[str, Any]]] = {
    "force_length": analyze_force_length,
    "force_velocity": analyze_force_velocity,
    "ramp_hold": analyze_ramp_hold,
    "small_steps": analyze_small_steps,
    "history": analyze_history,
}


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


# ----------------------------------------------------------------------- plots
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _kpa(x):
    return np.asarray(x) / 1e3


def plot_force_length(run: Run, path: Path) -> None:
    """Thesis Figs 1a and 2: imposed lengths, force traces, the XB and Hill curves."""
    plt = _plt()
    e, o = run.expansion, run.outputs
    L = _sweep_array(run, "length_nm")
    fa = _sweep_array(run, "f_act")
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    full = np.flatnonzero(fa == 1.0)
    shown = full[np.unique(np.linspace(0, full.size - 1, 16).round().astype(int))]
    cmap = plt.get_cmap("viridis")
    for j, i in enumerate(shown):
        c = cmap(j / max(1, len(shown) - 1))
        ax[0, 0].plot(e.t, o["cmd_length"][:, i], color=c, lw=1)
        ax[0, 1].plot(e.t, _kpa(o["force"][:, i]), color=c, lw=1)
    ax[0, 0].set(title="a  imposed lengths (Fig. 1a), activation 1 from t = 0",
                 xlabel="time (s)", ylabel="command length (nm)")
    ax[0, 1].set(title="b  force during the holds (16 of the lengths)", xlabel="time (s)",
                 ylabel="force (kN m$^{-2}$)")
    hill = HillMuscle()
    xs = np.linspace(400, 2100, 500)
    for a, col in ((1.0, "k"), (0.5, "0.6")):
        s = fa == a
        order = np.argsort(L[s])
        ax[1, 0].plot(L[s][order], _kpa(run.readouts["force"][s][order]), color=col, lw=1.5,
                      label=f"activation {a:g}")
        ax[1, 1].plot(xs, _kpa(hill.force_length_curve(xs, a)), color=col, lw=1.5,
                      label=f"activation {a:g}")
    for a_ in ax[1]:
        a_.axvspan(1120, 1200, color="tab:green", alpha=0.12, lw=0)
        a_.axvline(L0_NM, color="tab:green", lw=0.6, ls=":")
        a_.set(xlabel="half-sarcomere length (nm)", ylabel="active force (kN m$^{-2}$)",
               xlim=(400, 2100))
        a_.legend(loc="upper right", fontsize=8)
    fl = run.summary.get("by_activation", {}).get("1", {})
    ax[1, 0].set_title("c  cross-bridge model (Fig. 2a)")
    if fl:
        ax[1, 0].text(0.02, 0.95, f"zero at {fl['last_zero_force_length_below_L0_nm']:.0f} and "
                      f"{fl['first_zero_force_length_above_L0_nm']:.0f} nm\nplateau "
                      f"{fl['plateau_nm'][0]:.0f}-{fl['plateau_nm'][1]:.0f} nm\nascending "
                      f"limb {100 * (fl['ascending_over_descending_slope'] - 1):.0f}% steeper",
                      transform=ax[1, 0].transAxes, va="top", fontsize=8)
    ax[1, 1].set_title("d  Hill-type model, De Groote et al. 2016 (Fig. 2b)")
    fig.suptitle("Force-length: isometric holds, activation 1 (black) and 0.5 (grey)")
    _save(fig, path)


def plot_force_velocity(run: Run, path: Path) -> None:
    """Thesis Figs 1b and 3: imposed lengths, traces, the XB and Hill curves."""
    plt = _plt()
    e, o = run.expansion, run.outputs
    v = _sweep_array(run, "v_L0_per_s")
    fa = _sweep_array(run, "f_act")
    P = run.summary.get("passive_offset_N_per_m2", 0.0)
    fig, ax = plt.subplots(2, 3, figsize=(15, 8))
    grid = np.flatnonzero((fa == 1.0) & (np.abs(v * 2 - np.round(v * 2)) < 1e-9)
                          & (np.abs(v) >= 1))
    grid = np.concatenate([grid, np.flatnonzero((fa == 1.0) & np.isin(np.round(v, 6),
                                                                      [0.0, 0.2, 0.3]))])
    cmap = plt.get_cmap("coolwarm")
    win = (e.t > -0.1) & (e.t < 0.15)
    for i in grid:
        c = cmap((v[i] + 8) / 16)
        ax[0, 0].plot(e.t[win] * 1e3, o["cmd_length"][win, i], color=c, lw=1)
        ax[0, 1].plot(e.t[win] * 1e3, _kpa(o["force_active"][win, i]), color=c, lw=1)
        ax[0, 2].plot(e.t[win] * 1e3, _kpa(o["force"][win, i]), color=c, lw=1)
    ax[0, 0].axhline(1392, color="0.5", lw=0.6, ls=":")
    ax[0, 0].set(title="a  imposed lengths (Fig. 1b); 1392 nm at t = 0",
                 xlabel="time (ms)", ylabel="command length (nm)")
    ax[0, 1].set(title="b  cross-bridge force (red: shortening)", xlabel="time (ms)",
                 ylabel="bridge force (kN m$^{-2}$)")
    ax[0, 2].set(title=f"c  total force = bridges + offset {P / 1e3:g} kN m$^{{-2}}$",
                 xlabel="time (ms)", ylabel="total force (kN m$^{-2}$)")
    for a_ in ax[0, 1:]:
        a_.axvline(0, color="0.5", lw=0.6, ls=":")
        a_.axhline(0, color="0.5", lw=0.6)
    hill = HillMuscle()
    vs = np.linspace(-10, 10, 401)
    for a, col in ((1.0, "k"), (0.5, "0.6")):
        s = fa == a
        order = np.argsort(v[s])
        for a_ in (ax[1, 0], ax[1, 1]):
            a_.plot(v[s][order], _kpa(run.readouts["force"][s][order]), "-o", ms=2.5,
                    color=col, lw=1.3, label=f"total, activation {a:g}")
            a_.plot(v[s][order], _kpa(run.readouts["force_active"][s][order]), "--",
                    color=col, lw=1, label=f"bridges, activation {a:g}")
        ax[1, 2].plot(vs, _kpa(hill.force_velocity_curve(vs, a, 1392.0)), color=col, lw=1.5,
                      label=f"activation {a:g}")
        vmax = run.summary.get("by_activation", {}).get(f"{a:g}", {}).get(
            "max_shortening_velocity_L0_per_s")
        if vmax is not None and math.isfinite(vmax):
            ax[1, 1].axvline(vmax, color=col, lw=0.8, ls=":")
            ax[1, 1].annotate(f"Vmax {vmax:.3f} L0/s", (vmax, 0), xytext=(4, 8 if a == 1 else
                                                                          22),
                              textcoords="offset points", fontsize=8, color=col)
    ax[1, 0].set(title="d  cross-bridge model, force at 1392 nm (Fig. 3a)",
                 xlabel="velocity (L0/s, + = shortening)", ylabel="force (kN m$^{-2}$)")
    ax[1, 1].set(title="e  the same, near zero velocity", xlim=(-1, 1),
                 xlabel="velocity (L0/s, + = shortening)", ylabel="force (kN m$^{-2}$)")
    ax[1, 2].set(title="f  Hill-type model at 1392 nm (Fig. 3b)",
                 xlabel="velocity (L0/s, + = shortening)", ylabel="active force (kN m$^{-2}$)")
    for a_ in ax[1]:
        a_.axhline(0, color="0.5", lw=0.6)
        a_.axvline(0, color="0.5", lw=0.6, ls=":")
        a_.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Force-velocity: 50 ms ramps through 1392 nm, with a constant passive offset "
                 f"of {P:.3g} N m$^{{-2}}$ (the thesis's \"constant passive force\"; without it "
                 f"fast shortening falls slack)", fontsize=10)
    _save(fig, path)


def plot_ramp_hold(run: Run, path: Path) -> None:
    """Thesis Fig. 4 (a, b or c, d): imposed lengths and bridge force."""
    plt = _plt()
    e, o = run.expansion, run.outputs
    fixed_length = run.spec.name == "ramp_hold_length"
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    cmap = plt.get_cmap("viridis")
    win = e.t > -0.5
    vel = run.summary.get("velocity_nm_per_s", [math.nan] * e.n_variants)
    for i in range(e.n_variants):
        c = cmap(i / max(1, e.n_variants - 1))
        lab = (f"{vel[i]:.1f} nm/s" if fixed_length
               else f"to {run.readouts['end_length'][i]:.0f} nm")
        ax[0].plot(e.t[win], o["cmd_length"][win, i], color=c, lw=1, label=lab)
        ax[1].plot(e.t[win], _kpa(o["force_active"][win, i]), color=c, lw=1)
    panels = ("c", "d") if fixed_length else ("a", "b")
    ax[0].set(title=f"{panels[0]}  imposed lengths (Fig. 4{panels[0]})", xlabel="time (s)",
              ylabel="command length (nm)")
    ax[1].set(title=f"{panels[1]}  cross-bridge force (Fig. 4{panels[1]})", xlabel="time (s)",
              ylabel="bridge force (kN m$^{-2}$)")
    ax[0].legend(fontsize=7, ncol=2)
    fig.suptitle(run.spec.title + "; activation 1, t = 0 at the start of the stretch",
                 fontsize=10)
    _save(fig, path)


def plot_small_steps(run: Run, path: Path) -> None:
    """Thesis Fig. 5: imposed lengths, bridge force, bound fraction."""
    plt = _plt()
    e, o = run.expansion, run.outputs
    d = _sweep_array(run, "step_nm")
    P = run.summary.get("passive_offset_N_per_m2", 0.0)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    cmap = plt.get_cmap("plasma")
    win = (e.t > -0.01) & (e.t < 0.3)
    for i in range(e.n_variants):
        c = cmap(0.85 * i / max(1, e.n_variants - 1))
        ax[0].plot(e.t[win] * 1e3, o["cmd_length"][win, i], color=c, lw=1,
                   label=f"{d[i]:.2f} nm")
        ax[1].plot(e.t[win] * 1e3, _kpa(o["force_active"][win, i]), color=c, lw=1)
        ax[2].plot(e.t[win] * 1e3, o["f_bound"][win, i], color=c, lw=1)
    ax[0].set(title="a  imposed lengths (Fig. 5a)", xlabel="time (ms)",
              ylabel="command length (nm)")
    ax[1].axhline(0, color="0.5", lw=0.6)
    ax[1].set(title="b  cross-bridge force (Fig. 5b)", xlabel="time (ms)",
              ylabel="bridge force (kN m$^{-2}$)")
    ax[2].set(title="c  bound fraction: unchanged within the 1 ms step", xlabel="time (ms)",
              ylabel="f_bound")
    ax[0].legend(fontsize=7, ncol=2)
    fig.suptitle(f"Small steps at L0, activation 1, with a constant passive offset of {P:.3g} "
                 f"N m$^{{-2}}$ so that negative bridge force does not make the "
                 f"half-sarcomere slack", fontsize=10)
    _save(fig, path)


def plot_history(run: Run, path: Path) -> None:
    """Thesis Fig. 6: imposed lengths and bridge force coloured by rest time."""
    plt = _plt()
    e, o = run.expansion, run.outputs
    rest = _sweep_array(run, "rest_s")
    fig = plt.figure(figsize=(11, 10))
    gs = fig.add_gridspec(3, 2)
    ax = [fig.add_subplot(gs[0, :])]
    ax.append(fig.add_subplot(gs[1, :], sharex=ax[0]))
    ax_first = fig.add_subplot(gs[2, 0])
    ax_third = fig.add_subplot(gs[2, 1], sharey=ax_first)
    cmap = plt.get_cmap("viridis")
    win = e.t > -0.3
    order = np.argsort(rest)
    for seg, style in (("stretch1", "-"), ("stretch2", "--")):
        sp = e.span(order[-1], seg)
        tt = (np.arange(sp.start - 1, sp.stop + 600) - sp.start + 1) * e.dt_s
        ax_first.plot(tt, _kpa(o["force_active"][sp.start - 1:sp.stop + 600, order[-1]]),
                      "k", ls=style, lw=1.2, label=f"{seg[:-1]} {seg[-1]}")
    for j, i in enumerate(order):
        c = "k" if j == len(order) - 1 else cmap(j / max(1, len(order) - 1))
        sp = e.span(i, "stretch3")
        tt = (np.arange(sp.start - 1, sp.stop + 600) - sp.start + 1) * e.dt_s
        ax_third.plot(tt, _kpa(o["force_active"][sp.start - 1:sp.stop + 600, i]), color=c,
                      lw=1.1, label=f"rest {rest[i]:g} s")
    ax_first.set(title="c  first (short-range-stiffness peak) and second stretch",
                 xlabel="time (s) from the stretch's start", ylabel="bridge force (kN m$^{-2}$)")
    ax_third.set(title="d  third stretch after each rest: the peak returns with rest",
                 xlabel="time (s) from the stretch's start")
    ax_first.legend(fontsize=7)
    ax_third.legend(fontsize=7, ncol=2)
    for j, i in enumerate(order):
        last = j == len(order) - 1
        c = "k" if last else cmap(j / max(1, len(order) - 1))
        ax[0].plot(e.t[win], o["cmd_length"][win, i], color=c, lw=1.2 if last else 0.9,
                   label=f"rest {rest[i]:g} s")
        ax[1].plot(e.t[win], _kpa(o["force_active"][win, i]), color=c,
                   lw=1.2 if last else 0.9)
    ax[0].set(title="a  imposed lengths (Fig. 6a)", ylabel="command length (nm)")
    ax[1].set(title="b  cross-bridge force (Fig. 6b); the longest rest in black",
              xlabel="time (s) from the first stretch", ylabel="bridge force (kN m$^{-2}$)")
    ax[0].legend(fontsize=7, ncol=6, loc="upper right")
    fig.suptitle("History: ramp-releases at 118.2 nm/s from 1130 nm, rest before the third",
                 fontsize=10)
    _save(fig, path)


def plot_generic(run: Run, path: Path) -> None:
    """Lengths, force and bound fraction of every variant (protocols without an analysis)."""
    plt = _plt()
    e, o = run.expansion, run.outputs
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for i in range(min(e.n_variants, 12)):
        ax[0].plot(e.t, o["cmd_length"][:, i], lw=1, label=f"command {e.labels[i]}")
        ax[0].plot(e.t, o["hs_length"][:, i], lw=1, ls="--", label="half-sarcomere")
        ax[1].plot(e.t, _kpa(o["force"][:, i]), lw=1)
        ax[2].plot(e.t, o["f_bound"][:, i], lw=1, label="f_bound")
        ax[2].plot(e.t, o["f_act"][:, i], lw=1, ls=":", label="f_act")
    ax[0].set(ylabel="length (nm)", title=run.spec.title)
    ax[0].legend(fontsize=7)
    ax[1].set(ylabel="force (kN m$^{-2}$)")
    ax[2].set(ylabel="fraction", xlabel="time (s)")
    ax[2].legend(fontsize=7)
    _save(fig, path)


PLOTS: dict[str, Callable[[Run, Path], None]] = {
    "force_length": plot_force_length,
    "force_velocity": plot_force_velocity,
    "ramp_hold": plot_ramp_hold,
    "small_steps": plot_small_steps,
    "history": plot_history,
}


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    import matplotlib.pyplot as plt

    plt.close(fig)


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
