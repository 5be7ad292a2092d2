"""The analyses of the thesis's experiments: the figures a reader checks (ROS-free).

Each takes the :class:`~.protocol_run.Run` of a protocol and returns its summary (a
JSON-able dict); :data:`ANALYSES` maps a protocol's ``analysis`` key to its analysis.
:mod:`.thesis` runs them; units as there (lengths nm, force N m^-2, velocities L0/s,
+ = shortening).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..core.hill import HillMuscle
from .protocol_run import Run, sweep_array

#: The optimal half-sarcomere length of the thesis filaments, nm.
L0_NM = 1160.0


def _line_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    slope, intercept = np.polyfit(x, y, 1)
    return float(slope), float(intercept)


def analyze_force_length(run: Run) -> dict[str, Any]:
    """Zero crossings, plateau, limb slopes, activation scaling and force at L0."""
    L = sweep_array(run, "length_nm")
    fa = sweep_array(run, "f_act")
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

    v = sweep_array(run, "v_L0_per_s")
    fa = sweep_array(run, "f_act")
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
    dur = sweep_array(run, "stretch_s")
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
    d = sweep_array(run, "step_nm")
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
    rest = sweep_array(run, "rest_s")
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
    i = int(np.argmax(sweep_array(run, "rest_s")))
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
