"""Force-length guard: isometric trials from 0.4 to 1.8 l_opt, active and passive
(BENCHMARKS.md section 3), against the soleus's own isometric and passive data.

The source repository digitizes no whole force-length curve; the soleus data at hand are
Herzog & Leonard 2002's isometric trials at 0 and 9 mm and the slow (3 mm/s) passive
stretch (``herzog_leonard2002_*mm_per_s.csv``; the fibre at 0.96 l_opt at 0 mm). Scores:
the active force at 9 mm relative to 0 mm (active = total minus the passive trial's
force), the passive force at 3, 6 and 9 mm (RMSE, N), and the active force at l_opt
relative to F0 (the model's own scaling, 1 by construction for the cross-bridge sets).
The sweep (activation 1 and 0, 0.5 s settle, 0.3 s hold) is reported as curves.
Split: ``fit``.
"""

from __future__ import annotations

import numpy as np

from .herzog_leonard import FIBER_LENGTH_NORM0, SPEEDS_MM_PER_S, keypoints, trace_table
from .models import MuscleModel
from .protocols import ramp_protocol

SWEEP_NORM = tuple(np.round(np.arange(0.4, 1.81, 0.1), 2))
QUICK_SWEEP = (0.6, 1.0, 1.4)
PASSIVE_MM = (3.0, 6.0, 9.0)
HOLD_S = 0.3
SETTLE_S = 0.5


def data_points() -> dict:
    """Active ratio 9 mm / 0 mm and passive force at 3, 6, 9 mm from the 2002 trials."""
    ratios = []
    for s in SPEEDS_MM_PER_S:
        tab, kp = trace_table(s), keypoints()[s]
        t = tab["time_s"]
        m = (t > kp["stim_off_s"] - 0.3) & (t <= kp["stim_off_s"] - 0.1)
        p9 = np.mean(tab["passive_0_9_force_N"][t > t[-1] - 1.0])
        p0 = np.mean(tab["passive_0_9_force_N"][t < 0.5])
        ratios.append((np.mean(tab["iso_9mm_force_N"][m]) - p9)
                      / (np.mean(tab["iso_0mm_force_N"][m]) - p0))
    tab = trace_table(3.0)
    L, F = tab["passive_0_9_length_mm"], tab["passive_0_9_force_N"]
    passive = {}
    for mm in PASSIVE_MM:
        near = np.abs(L - mm) < 0.15
        passive[mm] = float(np.mean(F[near])) if mm < 9.0 else float(np.mean(
            F[tab["time_s"] > tab["time_s"][-1] - 1.0]))
    return {"active_ratio_9_0": float(np.mean(ratios)),
            "active_ratio_spread": float(np.std(ratios)),
            "passive_N": passive}


def run(model: MuscleModel, quick: bool = False, elastic_tendon: bool = False) -> dict:
    m = model.muscle
    per_mm = 1e-3 / (m.optimal_fiber_length_m * m.cos_alpha)
    lengths = list(QUICK_SWEEP if quick else SWEEP_NORM)
    at_mm = [FIBER_LENGTH_NORM0 + x * per_mm for x in (0.0, *PASSIVE_MM)]
    all_l = lengths + [1.0] + at_mm
    protos = []
    for a in (1.0, 0.0):
        for lf in all_l:
            protos.append(ramp_protocol(f"iso_{lf:.3f}_{a:g}", 0.0, 0.0, 0.0, 1.0, HOLD_S,
                                        hold_activation=a, settle_s=SETTLE_S,
                                        fiber_length_norm0=lf))
    traces = model.simulate(protos, elastic_tendon)
    F = [float(np.mean(tr.force_N[tr.t_s >= 0.8 * HOLD_S])) for tr in traces]
    n = len(all_l)
    total, passive = np.array(F[:n]), np.array(F[n:])
    active = total - passive
    ca = m.cos_alpha
    curve = {"fiber_length_norm": lengths,
             "active_norm": list(active[:len(lengths)] / (m.max_isometric_force_N * ca)),
             "passive_norm": list(passive[:len(lengths)] / (m.max_isometric_force_N * ca))}
    k = len(lengths)
    act_lopt = active[k] / (m.max_isometric_force_N * ca)
    a0, a9 = active[k + 1], active[k + 4]
    model_passive = dict(zip(PASSIVE_MM, passive[k + 2:k + 5]))
    d = data_points()
    ratio = float(a9 / a0) if a0 > 0 else None
    p_err = float(np.sqrt(np.mean([(model_passive[x] - d["passive_N"][x]) ** 2
                                   for x in PASSIVE_MM])))
    scores = {
        "active_ratio_error_fit": {
            "value": abs(ratio - d["active_ratio_9_0"]) if ratio is not None else None,
            "split": "fit", "better": "lower", "unit": "",
            "what": f"abs(F_active(9 mm)/F_active(0 mm) - data) (data "
                    f"{d['active_ratio_9_0']:.2f} +- {d['active_ratio_spread']:.2f})",
            "data": d["active_ratio_spread"]},
        "passive_rmse_N_fit": {
            "value": p_err, "split": "fit", "better": "lower", "unit": "N",
            "what": "RMSE of passive force at 3, 6, 9 mm (data " + ", ".join(
                f"{d['passive_N'][x]:.1f}" for x in PASSIVE_MM) + " N)"},
        "active_at_lopt_error_fit": {
            "value": abs(act_lopt - 1.0), "split": "fit", "better": "lower", "unit": "F0",
            "what": "abs(active force at l_opt / F0 - 1)"},
    }
    return {"tendon": "elastic" if elastic_tendon else "rigid", "curve": curve,
            "active_ratio_9_0": ratio, "passive_N": {str(k): float(v) for k, v in
                                                   model_passive.items()},
            "data": {"active_ratio_9_0": d["active_ratio_9_0"],
                     "passive_N": {str(k): v for k, v in d["passive_N"].items()}},
            "scores": scores,
            "data_source": {"tables": [f"herzog_leonard2002_{int(s)}mm_per_s.csv"
                                       for s in SPEEDS_MM_PER_S]}}
