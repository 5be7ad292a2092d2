"""Leonard, Joumaa & Herzog 2010: fully active myofibrils stretched far beyond filament
overlap (BENCHMARKS.md section 5). A half-sarcomere test: no tendon, the fibre stretched
from l_opt to 3.4 l_opt at 0.045 l_opt/s, active (activation 1 after a 1 s settle) and
passive. Data (``leonard2010_fig2.csv``, Fig 2 main panel, mean +- SD): active stress
1028 +- 164 kPa at a sarcomere length of 7.43 um (3.38 l_opt with l_opt = 2.2 um),
passive 262 +- 55 kPa at 6.29 um (2.86 l_opt); f_o = 200 kPa, so 5.1 and 1.3 f_o.
Model stress is its force over F0 (in f_o). Scores: |model - data| in f_o at both points.
Split: ``validation``.
"""

from __future__ import annotations

import numpy as np

from .data import load_table, source_of
from .models import MuscleModel
from .protocols import ramp_protocol

F_O_KPA = 200.0
L_OPT_UM = 2.2
END_NORM = 3.4
SPEED_NORM_PER_S = 0.045
QUICK_SPEED_NORM_PER_S = 0.6


def data_points() -> dict:
    t = load_table("leonard2010_fig2.csv", ("panel", "curve", "x", "y"))
    pts = {}
    for c in (1, 2, 3, 4):
        m = t.where(panel="main", curve=c)
        pts[c] = (t["x"][m], t["y"][m])
    # curves 1/2: horizontal/vertical error bars of the active point, 3/4 of the passive
    active = (float(np.mean(pts[1][0])), float(np.mean(pts[2][1])),
              float(np.ptp(pts[2][1]) / 2))
    passive = (float(np.mean(pts[3][0])), float(np.mean(pts[4][1])),
               float(np.ptp(pts[4][1]) / 2))
    out = {}
    for name, (sl, s, sd) in (("active", active), ("passive", passive)):
        out[name] = {"length_norm": sl / L_OPT_UM, "stress_fo": s / F_O_KPA,
                     "sd_fo": sd / F_O_KPA, "sarcomere_um": sl, "stress_kPa": s}
    return out


def protocols(lopt_m: float, quick: bool = False) -> list:
    """The active and the passive stretch (path = fibre along the path, lopt_m long)."""
    v = QUICK_SPEED_NORM_PER_S if quick else SPEED_NORM_PER_S
    dur = (END_NORM - 1.0) / v + 0.5
    return [ramp_protocol(f"leonard2010_{'active' if a else 'passive'}", 0.0,
                          (END_NORM - 1.0) * lopt_m, 0.5, v * lopt_m, dur, hold_activation=a,
                          settle_s=1.0) for a in (1.0, 0.0)]


def run(model: MuscleModel, quick: bool = False, elastic_tendon: bool = False) -> dict:
    d = data_points()
    lopt = model.muscle.optimal_fiber_length_m * model.muscle.cos_alpha
    protos = protocols(lopt, quick)
    traces = model.simulate(protos, False)
    F0 = model.muscle.max_isometric_force_N * model.muscle.cos_alpha
    res, curves = {}, {}
    for name, tr in zip(("active", "passive"), traces):
        stress = tr.force_N / F0
        Lx = 1.0 + tr.path_m / lopt  # the fibre's length, l_opt (no tendon)
        curves[name] = (Lx, stress)
        target = d[name]["length_norm"]
        res[name] = float(np.interp(target, Lx, stress))
    scores = {}
    for n in ("active", "passive"):
        scores[f"{n}_stress_fo_validation"] = {
            "value": res[n], "split": "validation", "better": "none", "unit": "f_o",
            "data": d[n]["stress_fo"],
            "what": f"{n} stress at {d[n]['length_norm']:.2f} l_opt (data +- "
                    f"{d[n]['sd_fo']:.2f} SD)"}
        scores[f"{n}_error_fo_validation"] = {
            "value": abs(res[n] - d[n]["stress_fo"]), "split": "validation",
            "better": "lower", "unit": "f_o", "data": d[n]["sd_fo"],
            "what": f"abs({n} stress - data) at {d[n]['length_norm']:.2f} l_opt (data "
                    "column: its SD)"}
    return {"tendon": "none (fibre)", "stress_fo": res, "data": d, "scores": scores,
            "_curves": curves,
            "data_source": source_of(load_table("leonard2010_fig2.csv"))}
