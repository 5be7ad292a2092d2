"""Short-range stiffness and its history (Campbell & Moss 2000, J Physiol 525:531;
BENCHMARKS.md section 4).

The fibre without tendon (a skinned-fibre experiment), held at 0.5 activation after a 1 s
settle at l_opt, gets three triangular stretch-release cycles of 6 % l_opt at 0.1 l_opt/s
(0.6 s up, 0.6 s down, the thesis's history protocol scaled to l_opt): the first two back
to back, the third after a rest R. Measured:

* elastic limit: the stretch (% l_opt) at which the force-stretch slope of the first
  stretch falls below half its initial value (data: about 0.5 % L0);
* short-range force of stretch k: the force rise over the first 1 % l_opt of the stretch;
  ``second_retained`` = that of stretch 2 over stretch 1 (data: reduced, i.e. < 1; the
  paper's figures give no single number here), ``third_equals_second`` the difference of
  stretch 3 after no rest and stretch 2 (data: the same);
* recovery: stretch 3's short-range force over stretch 1 against rest R, fitted with
  r(R) = r_inf - (r_inf - r_0) exp(-R / tau); data: a rate of about 1 s^-1 (tau 1 s).

Scores (all ``fit``): |elastic limit - 0.5| (% l_opt), the factor between tau and 1 s,
and the retained fraction as reported.
"""

from __future__ import annotations

import numpy as np

from .models import MuscleModel
from .protocols import Protocol, piecewise_linear

ACTIVATION = 0.5
STRETCH_NORM = 0.06
SPEED_NORM_PER_S = 0.1
SETTLE_S = 1.0
RESTS_S = (0.0, 0.25, 0.5, 1.0, 2.0, 5.0)
QUICK_RESTS_S = (0.0, 1.0, 5.0)
SHORT_RANGE_NORM = 0.01
DATA_ELASTIC_LIMIT_PCT = 0.5
DATA_RECOVERY_TAU_S = 1.0


def protocol(rest_s: float, lopt_m: float) -> Protocol:
    up = STRETCH_NORM / SPEED_NORM_PER_S
    A = STRETCH_NORM * lopt_m
    t0 = 0.2
    knots = [0.0, t0, t0 + up, t0 + 2 * up, t0 + 3 * up, t0 + 4 * up,
             t0 + 4 * up + rest_s + 1e-6, t0 + 5 * up + rest_s, t0 + 6 * up + rest_s,
             t0 + 6 * up + rest_s + 0.2]
    vals = [0.0, 0.0, A, 0.0, A, 0.0, 0.0, A, 0.0, 0.0]
    path, vel = piecewise_linear(knots, vals)
    starts = [t0, t0 + 2 * up, t0 + 4 * up + rest_s + 1e-6]
    return Protocol(name=f"srs_rest{rest_s:g}", duration_s=knots[-1], path_m=path,
                    velocity_m_per_s=vel, hold_activation=ACTIVATION, settle_s=SETTLE_S,
                    meta={"rest_s": rest_s, "stretch_starts_s": starts, "up_s": up})


#: The force before a stretch is read this long before it starts, s (so that a model
#: whose force jumps with the velocity's sign, a Hill curve, shows that jump).
BEFORE_S = 0.002


def short_range_force(t, F, start_s: float, speed_norm: float, norm: float) -> float:
    """Force rise from just before a stretch to ``norm`` (fraction of l_opt) into it."""
    f0, f1 = np.interp([start_s - BEFORE_S, start_s + norm / speed_norm], t, F)
    return float(f1 - f0)


def elastic_limit_pct(t, F, start_s: float, up_s: float, speed_norm: float) -> float | None:
    m = (t >= start_s) & (t <= start_s + up_s)
    x = (t[m] - start_s) * speed_norm * 100.0  # % l_opt
    f = F[m]
    if len(x) < 8:
        return None
    slope = np.gradient(f, x)
    k0 = max(2, int(np.searchsorted(x, 0.1)))  # the initial slope: first 0.1 % l_opt
    s0 = float(np.median(slope[1:k0 + 1]))
    if not s0 > 0:
        return None
    below = np.flatnonzero(slope[k0:] < 0.5 * s0)
    return float(x[k0 + below[0]]) if below.size else float(x[-1])


def fit_recovery(rests: np.ndarray, r: np.ndarray) -> tuple[float | None, float | None]:
    """(tau_s, r_inf) of r(R) = r_inf - (r_inf - r0) exp(-R/tau) (None if not fitted)."""
    from scipy.optimize import curve_fit

    r0 = float(r[0])
    if np.ptp(r) < 1e-3 * max(abs(r0), 1e-12):
        return None, float(r[-1])

    def f(R, tau, rinf):
        return rinf - (rinf - r0) * np.exp(-R / tau)

    try:
        hi = 1.5 * float(np.max(np.abs(r))) + 1e-9  # r_inf within the measured range
        (tau, rinf), _ = curve_fit(f, rests, r, p0=(1.0, float(np.clip(r[-1], -hi, hi))),
                                   bounds=([1e-3, -hi], [1e3, hi]))
    except (RuntimeError, ValueError):
        return None, float(r[-1])
    return float(tau), float(rinf)


def run(model: MuscleModel, quick: bool = False, elastic_tendon: bool = False) -> dict:
    lopt = model.muscle.optimal_fiber_length_m * model.muscle.cos_alpha
    rests = QUICK_RESTS_S if quick else RESTS_S
    protos = [protocol(R, lopt) for R in rests]
    traces = model.simulate(protos, False)  # a fibre experiment: no tendon
    rows = []
    for p, tr in zip(protos, traces):
        s1, s2, s3 = p.meta["stretch_starts_s"]
        srf = [short_range_force(tr.t_s, tr.force_N, s, SPEED_NORM_PER_S, SHORT_RANGE_NORM)
               for s in (s1, s2, s3)]
        rows.append({"rest_s": p.meta["rest_s"], "short_range_force_N": srf,
                     "elastic_limit_pct": elastic_limit_pct(tr.t_s, tr.force_N, s1,
                                                            p.meta["up_s"],
                                                            SPEED_NORM_PER_S)})
    first = rows[0]["short_range_force_N"]
    f1 = first[0]
    retained = first[1] / f1 if f1 > 0 else None
    third_same = abs(first[2] - first[1]) / f1 if f1 > 0 else None
    R = np.array([r["rest_s"] for r in rows])
    rec = np.array([r["short_range_force_N"][2] / r["short_range_force_N"][0]
                    if r["short_range_force_N"][0] > 0 else np.nan for r in rows])
    tau, rinf = fit_recovery(R, rec) if np.all(np.isfinite(rec)) else (None, None)
    lim = rows[0]["elastic_limit_pct"]
    scores = {
        "elastic_limit_pct_fit": {
            "value": lim, "split": "fit", "better": "none", "unit": "% l_opt",
            "data": DATA_ELASTIC_LIMIT_PCT, "what": "elastic limit of the first stretch"},
        "elastic_limit_error_pct_fit": {
            "value": abs(lim - DATA_ELASTIC_LIMIT_PCT) if lim is not None else None,
            "split": "fit", "better": "lower", "unit": "% l_opt",
            "what": "abs(elastic limit - 0.5 % l_opt)"},
        "recovery_tau_s_fit": {
            "value": tau, "split": "fit", "better": "none", "unit": "s",
            "data": DATA_RECOVERY_TAU_S,
            "what": "recovery time constant of the short-range force with rest"},
        "recovery_tau_factor_fit": {
            "value": max(tau / DATA_RECOVERY_TAU_S, DATA_RECOVERY_TAU_S / tau)
            if tau else None, "split": "fit", "better": "lower", "unit": "x",
            "what": "factor between the recovery time constant and 1 s (n/a: no recovery)"},
        "second_stretch_retained_fit": {
            "value": retained, "split": "fit", "better": "none", "unit": "",
            "what": "short-range force of stretch 2 / stretch 1 (data: below 1)"},
        "third_equals_second_fit": {
            "value": third_same, "split": "fit", "better": "lower", "unit": "",
            "what": "abs(stretch 3 at no rest - stretch 2) / stretch 1 (data: about 0)"},
    }
    return {"tendon": "none (fibre)", "trials": rows, "recovery": {
        "rest_s": list(R), "ratio": list(rec), "tau_s": tau, "r_inf": rinf},
        "scores": scores,
        "_curves": {p.meta["rest_s"]: (tr.t_s, tr.force_N) for p, tr in zip(protos, traces)}}
