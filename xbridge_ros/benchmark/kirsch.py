"""Kirsch, Boskov & Rymer 1994: stiffness and damping of the soleus under band-limited
noise (BENCHMARKS.md section 1).

Cells: amplitudes 0.4, 0.8, 1.6 mm x bandwidths 15, 35, 90 Hz x force levels (default
2.5, 5, 8, 11.5 N; --quick: 0.8 mm 35 Hz and 1.6 mm 15/90 Hz at 5 N). Each trial: a
settling hold at the activation that gives the level isometrically, then the 6.15 s
perturbation. The mean force over the perturbation (``force_N``) is where the data lines
are read. Identification (:mod:`.identification`) on the model's force resampled at
1 kHz. Data: K lines per cell from the digitized soleus points of Figs 9A, 9B and 12
(none for 0.8 mm 90 Hz), B lines from Fig 12 (0.8 mm 35 Hz) and Fig 10 (per bandwidth).
Split: the 0.8 mm 35 Hz cells and Fig 3 (gain and phase at 1.6 mm, 15 and 90 Hz, 5 N)
are ``fit``; the other cells ``validation``.
"""

from __future__ import annotations

import numpy as np

from .calibration import activation_for_force
from .data import linear_fit, load_table, source_of
from .identification import identify
from .models import MuscleModel
from .protocols import KIRSCH_AMPLITUDES_MM, KIRSCH_BANDWIDTHS_HZ, kirsch_protocol

FORCE_LEVELS_N = (2.5, 5.0, 8.0, 11.5)
QUICK_CELLS = ((0.8, 35.0, 5.0), (1.6, 15.0, 5.0), (1.6, 90.0, 5.0))
ANALYSIS_RATE_HZ = 1000.0
FIT_CELLS = ((0.8, 35.0),)
FIG3_FORCE_N = 5.0


def split_of(amplitude_mm: float, bandwidth_hz: float) -> str:
    return "fit" if (amplitude_mm, bandwidth_hz) in FIT_CELLS else "validation"


def data_lines() -> dict:
    """{(amplitude, bandwidth): {"K": line, "B": line}} from the tables (soleus)."""
    kt = load_table("kirsch1994_stiffness.csv",
                    ("figure", "amplitude_mm", "bandwidth_hz", "muscle", "force_N",
                     "K_N_per_mm"))
    bt = load_table("kirsch1994_damping.csv",
                    ("figure", "amplitude_mm", "bandwidth_hz", "muscle", "force_N",
                     "B_N_s_per_mm"))
    out: dict = {}
    for A in KIRSCH_AMPLITUDES_MM:
        for bw in KIRSCH_BANDWIDTHS_HZ:
            d: dict = {}
            m = kt.where(amplitude_mm=A, bandwidth_hz=bw, muscle="soleus")
            if m.sum() >= 3:
                d["K"] = linear_fit(kt["force_N"][m], kt["K_N_per_mm"][m])
                d["K"]["figures"] = sorted(set(kt["figure"][m]))
            m = bt.where(amplitude_mm=A, bandwidth_hz=bw, muscle="soleus")
            if m.sum() < 3:
                m = bt.where(amplitude_mm=None, bandwidth_hz=bw, muscle="soleus")
            if m.sum() >= 3:
                d["B"] = linear_fit(bt["force_N"][m], bt["B_N_s_per_mm"][m])
                d["B"]["figures"] = sorted(set(bt["figure"][m]))
            out[(A, bw)] = d
    return out


def fig3_data() -> dict:
    """{(panel, bandwidth): (freq_hz, value)} of Fig 3 (1.6 mm, 5 N)."""
    t = load_table("kirsch1994_fig3.csv", ("panel", "amplitude_mm", "bandwidth_hz",
                                           "frequency_hz", "value"))
    out = {}
    for panel in ("gain", "phase", "coherence"):
        for bw in (15.0, 90.0):
            m = t.where(panel=panel, bandwidth_hz=bw)
            order = np.argsort(t["frequency_hz"][m])
            out[(panel, bw)] = (t["frequency_hz"][m][order], t["value"][m][order])
    return out


def cells(quick: bool) -> list[tuple[float, float, float]]:
    if quick:
        return list(QUICK_CELLS)
    return [(A, bw, F) for F in FORCE_LEVELS_N for A in KIRSCH_AMPLITUDES_MM
            for bw in KIRSCH_BANDWIDTHS_HZ]


def _line(d: dict | None, F: float) -> float | None:
    return None if d is None else d["slope"] * F + d["intercept"]


def run(model: MuscleModel, quick: bool = False, elastic_tendon: bool = False) -> dict:
    """Simulate and score every cell; returns the experiment's result for this model."""
    lines = data_lines()
    todo = cells(quick)
    activation = {F: activation_for_force(model, F, 1.0, elastic_tendon)
                  for F in sorted({c[2] for c in todo})}
    protos = [kirsch_protocol(A, bw, activation[F]) for A, bw, F in todo]
    traces = model.simulate(protos, elastic_tendon)
    out_cells, spectra = [], {}
    for (A, bw, F), p, tr in zip(todo, protos, traces):
        t = np.arange(0.0, p.duration_s, 1.0 / ANALYSIS_RATE_HZ)
        x_mm = p.path_m(t) * 1e3
        dx = p.velocity_m_per_s(t) * 1e3
        force = np.interp(t, tr.t_s, tr.force_N)
        y = force - force[0]
        imp = identify(x_mm, y, dx, ANALYSIS_RATE_HZ, bw)
        Fm = float(np.mean(force))
        d = lines[(A, bw)]
        dK, dB = _line(d.get("K"), Fm), _line(d.get("B"), Fm)
        cell = {"amplitude_mm": A, "bandwidth_hz": bw, "target_force_N": F,
                "activation": activation[F], "force_N": Fm,
                "K_N_per_mm": imp.K_N_per_mm, "B_N_s_per_mm": imp.B_N_s_per_mm,
                "vaf": imp.vaf, "data_K_N_per_mm": dK, "data_B_N_s_per_mm": dB,
                "data_K_spread_N_per_mm": d["K"]["residual_sd"] if "K" in d else None,
                "data_B_spread_N_s_per_mm": d["B"]["residual_sd"] if "B" in d else None,
                "K_over_data": imp.K_N_per_mm / dK if dK else None,
                "B_over_data": imp.B_N_s_per_mm / dB if dB else None,
                "slack_fraction": float(np.mean(force <= 1e-3 * max(F, 1e-9))),
                "split": split_of(A, bw)}
        cell.update({k: v for k, v in imp.summary().items()
                     if k not in ("K_N_per_mm", "B_N_s_per_mm", "vaf")})
        out_cells.append(cell)
        spectra[(A, bw, F)] = (imp.freq_hz, imp.H, imp.coherence_sq, imp.band_hz)
    scores = _scores(out_cells, spectra)
    return {"tendon": "elastic" if elastic_tendon else "rigid", "cells": out_cells,
            "scores": scores, "_spectra": spectra,
            "data_lines": {f"{A}mm_{bw:g}Hz": v for (A, bw), v in lines.items()},
            "data_source": source_of(load_table("kirsch1994_stiffness.csv"))}


def _log_err(cells_: list[dict], key: str) -> float | None:
    v = [abs(np.log(c[key])) for c in cells_ if c[key] is not None and c[key] > 0
         and np.isfinite(c[key])]
    bad = [c for c in cells_ if c[key] is not None and not (c[key] > 0)]
    if not v and not bad:
        return None
    # a non-positive or unidentifiable estimate counts as a factor-of-10 error
    v += [np.log(10.0)] * len(bad)
    return float(np.exp(np.median(v)))


def _spread(cells_: list[dict], q: str) -> float | None:
    """1 + the median relative scatter of the data points about their line at the cells."""
    unit = "N_per_mm" if q == "K" else "N_s_per_mm"
    v = [c[f"data_{q}_spread_{unit}"] / c[f"data_{q}_{unit}"] for c in cells_
         if c[f"data_{q}_spread_{unit}"] is not None and c[f"data_{q}_{unit}"]
         and c[f"data_{q}_{unit}"] > 0]
    return 1.0 + float(np.median(v)) if v else None


def _scores(cells_: list[dict], spectra: dict) -> dict:
    s: dict = {}
    for split in ("fit", "validation"):
        cs = [c for c in cells_ if c["split"] == split]
        if not cs:
            continue
        s[f"K_factor_{split}"] = {
            "value": _log_err(cs, "K_over_data"), "split": split, "better": "lower",
            "unit": "x", "data": _spread(cs, "K"),
            "what": "median factor between model and data K, either way (1 = exact; data "
                    "column: 1 + the data's median relative scatter about its line)"}
        s[f"B_factor_{split}"] = {
            "value": _log_err(cs, "B_over_data"), "split": split, "better": "lower",
            "unit": "x", "data": _spread(cs, "B"),
            "what": "median factor between model and data B, either way (1 = exact; data "
                    "column as K)"}
        for q in ("K", "B"):
            r = [c[f"{q}_over_data"] for c in cs if c[f"{q}_over_data"] is not None
                 and np.isfinite(c[f"{q}_over_data"])]
            s[f"{q}_ratio_{split}"] = {
                "value": float(np.median(r)) if r else None, "split": split,
                "better": "none", "unit": "x", "data": 1.0,
                "what": f"median model / data {q} (above 1: too "
                        + ("stiff, below: too soft)" if q == "K"
                           else "much damping, below: too little)")}
        vafs = [c["vaf"] for c in cs if np.isfinite(c["vaf"])]
        s[f"vaf_{split}"] = {"value": float(np.mean(vafs)) if vafs else None, "split": split,
                             "better": "higher", "unit": "",
                             "what": "mean spring-damper VAF (Kirsch's data: 0.78-0.99)",
                             "data": [0.78, 0.99]}
    g = fig3_scores(spectra)
    if g:
        s.update(g)
    return s


def fig3_scores(spectra: dict) -> dict:
    """Gain (relative RMS) and phase (deg RMS) errors against Fig 3 (1.6 mm, 5 N)."""
    data = fig3_data()
    gerr, perr = [], []
    for bw in (15.0, 90.0):
        key = (1.6, bw, FIG3_FORCE_N)
        if key not in spectra:
            return {}
        f, H, _, _ = spectra[key]
        fg, g = data[("gain", bw)]
        fp, ph = data[("phase", bw)]
        mg = (fg >= 4.0) & (fg <= bw)
        mp = (fp >= 4.0) & (fp <= bw)
        gm = np.interp(fg[mg], f, np.abs(H))
        Hp = np.interp(fp[mp], f, H.real) + 1j * np.interp(fp[mp], f, H.imag)
        dphi = np.angle(Hp * np.exp(-1j * np.radians(ph[mp])))  # wrapped to (-pi, pi]
        gerr.append(np.sqrt(np.mean((gm / g[mg] - 1.0) ** 2)))
        perr.append(np.degrees(np.sqrt(np.mean(dphi ** 2))))
    return {"fig3_gain_error_fit": {"value": float(np.mean(gerr)), "split": "fit",
                                    "better": "lower", "unit": "rel",
                                    "what": "RMS relative gain error, Fig 3 (1.6 mm, 15/90 Hz)"},
            "fig3_phase_error_fit": {"value": float(np.mean(perr)), "split": "fit",
                                     "better": "lower", "unit": "deg",
                                     "what": "RMS phase error, Fig 3 (1.6 mm, 15/90 Hz)"}}
