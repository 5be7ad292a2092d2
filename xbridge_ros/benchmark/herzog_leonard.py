"""Herzog & Leonard 2002: active lengthening of the fully active cat soleus and the force
enhancement it leaves (BENCHMARKS.md section 2).

For each speed (3, 9, 27 mm/s; tables ``herzog_leonard2002_*mm_per_s.csv``): ramps of the
path 0->9, 3->9 and 6->9 mm, isometric trials at 0 and 9 mm and a passive 0->9 mm stretch.
The protocol is read off the data: each ramp's path length is the measured one's start
and end with the ramp at the nominal speed, timed where the measured length crosses 5 %
and 95 % of the stretch (the isometric trials at their nominal 0 and 9 mm: the length
column of Fig 7B's 0 mm trial reads 9 mm, its forces are those of 0 mm); stimulation
(excitation 1) on and off where the isometric 0 mm force crosses half its maximum
(``herzog_leonard2002_keypoints.csv``). The fibre starts at 0.96 l_opt at 0 mm (VEXAT's
hand-found start, ``simulationParametersHerzogLeonard2002.csv``).

Scores per speed: force RMSE (N) of the three ramp trials in the windows ramp, ramp end to
stimulation off, and after stimulation off; of the isometric trials; and the errors of
peak force, residual force enhancement (RFE: ramp 0->9 minus isometric 9 mm at
stimulation off) and passive force enhancement (PFE: the 0->9 ramp minus the passive
stretch over the trial's last second) against the data. 9 mm/s is ``fit``; 3
and 27 mm/s are ``validation``.
"""

from __future__ import annotations

import numpy as np

from .data import load_table, source_of
from .models import MuscleModel
from .protocols import Protocol, piecewise_linear

SPEEDS_MM_PER_S = (3.0, 9.0, 27.0)
QUICK_SPEEDS = (9.0,)
TRIALS = ("iso_0mm", "iso_9mm", "ramp_6_9", "ramp_3_9", "ramp_0_9", "passive_0_9")
RAMPS = ("ramp_0_9", "ramp_3_9", "ramp_6_9")
FIBER_LENGTH_NORM0 = 0.96
NOMINAL_ISO_MM = {"iso_0mm": 0.0, "iso_9mm": 9.0}
PFE_WINDOW_S = 1.0
QUICK_DURATION_AFTER_OFF_S = 2.0


def split_of(speed: float) -> str:
    return "fit" if speed == 9.0 else "validation"


def keypoints() -> dict:
    t = load_table("herzog_leonard2002_keypoints.csv",
                   ("speed_mm_per_s", "stim_on_s", "stim_off_s", "peak_force_N",
                    "force_at_stim_off_N", "isometric_9mm_force_N", "rfe_N", "pfe_N"))
    out = {}
    for i, v in enumerate(t["speed_mm_per_s"]):
        out[float(v)] = {k: float(t[k][i]) for k in t.columns}
    return out


def trace_table(speed: float):
    cols = ["time_s"] + [f"{tr}_{q}" for tr in TRIALS for q in ("force_N", "length_mm")]
    return load_table(f"herzog_leonard2002_{int(speed)}mm_per_s.csv", tuple(cols))


def protocols(speed: float, quick: bool = False) -> list[Protocol]:
    """The six trials at one speed (see the module doc)."""
    kp = keypoints()[speed]
    tab = trace_table(speed)
    t = tab["time_s"]
    duration = float(t[-1])
    if quick:
        duration = min(duration, kp["stim_off_s"] + QUICK_DURATION_AFTER_OFF_S)
    stim = ((kp["stim_on_s"], kp["stim_off_s"], 1.0),)
    out = []
    for trial in TRIALS:
        L = tab[f"{trial}_length_mm"]
        L0 = float(np.round(np.median(L[t < 0.5]) / 3.0) * 3.0)   # 0, 3, 6 or 9 mm
        L1 = float(np.round(np.median(L[t > duration - 0.5]) / 3.0) * 3.0)
        if trial.startswith("iso_"):
            # nominal: the length column of Fig 7B's 0 mm trial (L51) reads 9 mm while
            # its force (22 N active, 0.4 N passive) is that of the 0 mm trials
            L0 = L1 = NOMINAL_ISO_MM[trial]
        excite = () if trial.startswith("passive") else stim
        meta = {"trial": trial, "speed_mm_per_s": speed, "stim_on_s": kp["stim_on_s"],
                "stim_off_s": kp["stim_off_s"], "start_mm": L0, "end_mm": L1}
        if L1 > L0:
            s = L1 - L0
            i5 = int(np.argmax(L > L0 + 0.05 * s))
            i95 = int(np.argmax(L > L0 + 0.95 * s))
            mid = 0.5 * (t[i5] + t[i95])
            r0, r1 = mid - 0.5 * s / speed, mid + 0.5 * s / speed
            path, vel = piecewise_linear([0.0, r0, r1, max(duration, r1 + 1e-6)],
                                         [L0 * 1e-3, L0 * 1e-3, L1 * 1e-3, L1 * 1e-3])
            meta.update(ramp_start_s=r0, ramp_end_s=r1)
        else:
            path, vel = piecewise_linear([0.0, duration], [L0 * 1e-3, L0 * 1e-3])
        out.append(Protocol(name=f"{trial}_{speed:g}mm_per_s", duration_s=duration,
                            path_m=path, velocity_m_per_s=vel, stim=excite,
                            fiber_length_norm0=FIBER_LENGTH_NORM0, meta=meta))
    return out


def _rmse(a: np.ndarray, b: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean((a - b) ** 2))) if len(a) else None


def _mean_window(t: np.ndarray, F: np.ndarray, t0: float, t1: float) -> float:
    m = (t > t0) & (t <= t1)
    return float(np.mean(F[m]))


def run(model: MuscleModel, quick: bool = False, elastic_tendon: bool = False) -> dict:
    kps = keypoints()
    speeds = QUICK_SPEEDS if quick else SPEEDS_MM_PER_S
    protos = [p for s in speeds for p in protocols(s, quick)]
    traces = model.simulate(protos, elastic_tendon)
    per_speed, scores, curves = [], {}, {}
    for s in speeds:
        kp = kps[s]
        tab = trace_table(s)
        td = tab["time_s"]
        mine = {p.meta["trial"]: (p, tr) for p, tr in zip(protos, traces)
                if p.meta["speed_mm_per_s"] == s}
        T_end = mine["ramp_0_9"][0].duration_s
        keep = td <= T_end
        td = td[keep]
        res: dict = {"speed_mm_per_s": s, "split": split_of(s)}
        model_F = {k: np.interp(td, tr.t_s, tr.force_N) for k, (p, tr) in mine.items()}
        data_F = {k: tab[f"{k}_force_N"][keep] for k in TRIALS}
        curves[s] = {"t_s": td, "model": model_F, "data": data_F,
                     "stim_off_s": kp["stim_off_s"]}
        off = kp["stim_off_s"]
        win = {"ramp": [], "hold": [], "after": []}
        for k in RAMPS:
            p = mine[k][0]
            r0, r1 = p.meta["ramp_start_s"], p.meta["ramp_end_s"]
            for name, (a, b) in (("ramp", (r0, r1)), ("hold", (r1, off)),
                                 ("after", (off, T_end))):
                m = (td >= a) & (td < b)
                win[name].append(_rmse(model_F[k][m], data_F[k][m]))
        for name, v in win.items():
            res[f"rmse_{name}_N"] = float(np.mean(v))
        iso = [(td >= kp["stim_on_s"]) & (td < T_end)] * 2
        res["rmse_isometric_N"] = float(np.mean([
            _rmse(model_F[k][m], data_F[k][m]) for k, m in zip(("iso_0mm", "iso_9mm"), iso)]))
        res["rmse_passive_N"] = _rmse(model_F["passive_0_9"], data_F["passive_0_9"])
        tm, Fm = mine["ramp_0_9"][1].t_s, mine["ramp_0_9"][1].force_N
        res["peak_force_N"] = float(np.max(Fm))
        f_off = _mean_window(tm, Fm, off - 0.3, off - 0.1)
        f_iso = _mean_window(mine["iso_9mm"][1].t_s, mine["iso_9mm"][1].force_N,
                             off - 0.3, off - 0.1)
        res["force_at_stim_off_N"] = f_off
        res["isometric_9mm_force_N"] = f_iso
        res["rfe_N"] = f_off - f_iso
        w0, w1 = T_end - PFE_WINDOW_S, T_end  # the trial's last second
        res["pfe_N"] = (_mean_window(tm, Fm, w0, w1)
                        - _mean_window(mine["passive_0_9"][1].t_s,
                                       mine["passive_0_9"][1].force_N, w0, w1))
        for k in ("peak_force_N", "force_at_stim_off_N", "isometric_9mm_force_N", "rfe_N"):
            res[f"data_{k}"] = kp[k]
        # the data's PFE over the same window (the trial may be shortened by --quick)
        res["data_pfe_N"] = (_mean_window(td, data_F["ramp_0_9"], w0, w1)
                             - _mean_window(td, data_F["passive_0_9"], w0, w1))
        per_speed.append(res)
    for split in ("fit", "validation"):
        rs = [r for r in per_speed if r["split"] == split]
        if not rs:
            continue

        def add(name, value, what, unit="N", split=split):
            scores[f"{name}_{split}"] = {"value": value, "split": split, "better": "lower",
                                         "unit": unit, "what": what}

        add("rmse_ramp_N", float(np.mean([r["rmse_ramp_N"] for r in rs])),
            "force RMSE during the ramps (3 ramp trials)")
        add("rmse_hold_N", float(np.mean([r["rmse_hold_N"] for r in rs])),
            "force RMSE from ramp end to stimulation off")
        add("rmse_after_N", float(np.mean([r["rmse_after_N"] for r in rs])),
            "force RMSE after stimulation off")
        add("rmse_isometric_N", float(np.mean([r["rmse_isometric_N"] for r in rs])),
            "force RMSE of the isometric 0 and 9 mm trials")
        add("peak_error_N", float(np.mean([abs(r["peak_force_N"] - r["data_peak_force_N"])
                                          for r in rs])), "abs(peak force - data), 0->9 mm")
        add("rfe_error_N", float(np.mean([abs(r["rfe_N"] - r["data_rfe_N"]) for r in rs])),
            "abs(RFE - data RFE) (data: " + ", ".join(f"{r['data_rfe_N']:.1f}" for r in rs)
            + " N)")
        add("pfe_error_N", float(np.mean([abs(r["pfe_N"] - r["data_pfe_N"]) for r in rs])),
            "abs(PFE - data PFE) (data: " + ", ".join(f"{r['data_pfe_N']:.1f}" for r in rs)
            + " N)")
    return {"tendon": "elastic" if elastic_tendon else "rigid", "speeds": per_speed,
            "scores": scores, "_curves": curves,
            "fiber_length_norm0": FIBER_LENGTH_NORM0,
            "data_source": source_of(trace_table(9.0))}
