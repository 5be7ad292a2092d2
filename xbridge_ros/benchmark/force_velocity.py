"""Force-velocity guard: Herzog & Leonard 1997 isokinetic ramps (BENCHMARKS.md section 3).

Ten trials of the fully active cat soleus (Fig 1A, ``herzog_leonard1997_fig1a.csv``):
4 mm ramps of the path, five shortening (+4 -> 0 mm) and five lengthening (-4 -> 0 mm), at
about 2.6 to 24 mm/s (0.06-0.55 l_opt/s), timed by the digitized length curves;
stimulation on at 0.35 s (where the digitized force first rises) to the end. The path's
0 mm is the fibre at l_opt. The 1997 muscle was stronger than the 2002 one (about 43 N
before the shortening ramps), so forces are compared normalised by each trial's force at
the ramp's start: the score is the RMS error of F(ramp end) / F(ramp start) over the
shortening and over the lengthening trials, and the RMS error of the normalised trace from
the ramp start to the end. Sub-maximal activation: the source repository digitizes no
sub-maximal trial, so it is not scored. Split: ``fit`` (force-velocity may be fitted).
"""

from __future__ import annotations

import numpy as np

from .data import load_table, source_of
from .models import MuscleModel
from .protocols import Protocol, piecewise_linear

STIM_ON_S = 0.35
QUICK_TRIALS = (2, 7)


def trials() -> list[dict]:
    t = load_table("herzog_leonard1997_fig1a.csv", ("trial", "start_mm", "end_mm",
                                                    "ramp_start_s", "ramp_end_s", "time_s",
                                                    "force_N"))
    out = []
    for k in sorted(set(t["trial"].astype(int))):
        m = t["trial"] == k
        order = np.argsort(t["time_s"][m])
        i = np.flatnonzero(m)[0]
        out.append({"trial": int(k), "start_mm": float(t["start_mm"][i]),
                    "end_mm": float(t["end_mm"][i]),
                    "ramp_start_s": float(t["ramp_start_s"][i]),
                    "ramp_end_s": float(t["ramp_end_s"][i]),
                    "t_s": t["time_s"][m][order], "F_N": t["force_N"][m][order]})
    return out


def protocol(tr: dict) -> Protocol:
    dur = float(tr["t_s"][-1])
    path, vel = piecewise_linear([0.0, tr["ramp_start_s"], tr["ramp_end_s"], dur],
                                 [tr["start_mm"] * 1e-3, tr["start_mm"] * 1e-3,
                                  tr["end_mm"] * 1e-3, tr["end_mm"] * 1e-3])
    speed = abs(tr["end_mm"] - tr["start_mm"]) / (tr["ramp_end_s"] - tr["ramp_start_s"])
    return Protocol(name=f"hl1997_trial{tr['trial']}", duration_s=dur, path_m=path,
                    velocity_m_per_s=vel, stim=((STIM_ON_S, dur + 1.0, 1.0),),
                    fiber_length_norm0=1.0,
                    meta={"trial": tr["trial"], "speed_mm_per_s": speed,
                          "shortening": tr["end_mm"] < tr["start_mm"]})


def run(model: MuscleModel, quick: bool = False, elastic_tendon: bool = False) -> dict:
    trs = [t for t in trials() if not quick or t["trial"] in QUICK_TRIALS]
    protos = [protocol(t) for t in trs]
    traces = model.simulate(protos, elastic_tendon)
    rows, curves = [], {}
    for tr, p, sim in zip(trs, protos, traces):
        r0, r1 = tr["ramp_start_s"], tr["ramp_end_s"]
        d0, d1 = np.interp([r0, r1], tr["t_s"], tr["F_N"])
        m0, m1 = np.interp([r0, r1], sim.t_s, sim.force_N)
        keep = tr["t_s"] >= r0
        dn = tr["F_N"][keep] / d0
        mn = np.interp(tr["t_s"][keep], sim.t_s, sim.force_N) / m0 if m0 > 0 else \
            np.full(keep.sum(), np.nan)
        rows.append({"trial": tr["trial"], "shortening": p.meta["shortening"],
                     "speed_mm_per_s": p.meta["speed_mm_per_s"],
                     "speed_lopt_per_s": p.meta["speed_mm_per_s"] * 1e-3
                     / model.muscle.optimal_fiber_length_m,
                     "data_ratio": float(d1 / d0), "ratio": float(m1 / m0) if m0 > 0 else None,
                     "trace_rmse": float(np.sqrt(np.mean((mn - dn) ** 2))),
                     "split": "fit"})
        curves[tr["trial"]] = {"t_s": sim.t_s, "F_N": sim.force_N, "data_t_s": tr["t_s"],
                               "data_F_N": tr["F_N"]}
    scores = {}
    for label, short in (("shortening", True), ("lengthening", False)):
        rs = [r for r in rows if r["shortening"] == short]
        if not rs:
            continue
        err = [(r["ratio"] - r["data_ratio"]) if r["ratio"] is not None else 1.0 for r in rs]
        scores[f"{label}_ratio_error_fit"] = {
            "value": float(np.sqrt(np.mean(np.square(err)))), "split": "fit",
            "better": "lower", "unit": "F/F_start",
            "what": f"RMS error of F(end)/F(start) of the {label} ramps "
                    f"(data {min(r['data_ratio'] for r in rs):.2f}-"
                    f"{max(r['data_ratio'] for r in rs):.2f})"}
    scores["trace_rmse_fit"] = {"value": float(np.nanmean([r["trace_rmse"] for r in rows])),
                                "split": "fit", "better": "lower", "unit": "F/F_start",
                                "what": "RMS error of the normalised force from ramp start"}
    return {"tendon": "elastic" if elastic_tendon else "rigid", "trials": rows,
            "scores": scores, "_curves": curves,
            "data_source": source_of(load_table("herzog_leonard1997_fig1a.csv"))}
