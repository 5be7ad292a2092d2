"""System identification of the impedance experiments (Kirsch, Boskov & Rymer 1994).

Given path-length change x (mm) and force y (N; minus its value at the perturbation's
start) sampled at fs: Welch cross and auto spectra (Hamming window, 8 segments with 50 %
overlap: segment length 2 N / 9), H = Gyx / Gxx, coherence^2 = |Gxy|^2 / (Gxx Gyy). The
band runs from 4 Hz to the bandwidth, shrunk at each end while coherence^2 < 0.67 there.
The spring-damper H = K + i w B is fitted over the band by linear least squares on the
complex H (equal weight per frequency): K (N/mm), B (N s/mm). Gain and phase errors are
the RMS differences between |H| and |K + i w B| (relative) and their phases (deg). The
variance accounted for (VAF) of the spring-damper in the time domain is
1 - var(y - K x - B dx/dt) / var(y).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

COHERENCE_SQ_THRESHOLD = 0.67
BAND_LOW_HZ = 4.0
N_SEGMENTS = 8


@dataclass
class Impedance:
    """The spring-damper of one trial and the spectra behind it."""

    K_N_per_mm: float
    B_N_s_per_mm: float
    vaf: float
    band_hz: tuple[float, float]
    gain_error_rel: float
    phase_error_deg: float
    mean_coherence_sq: float
    freq_hz: np.ndarray
    H: np.ndarray
    coherence_sq: np.ndarray

    def summary(self) -> dict:
        """The numbers (no spectra) for a JSON summary."""
        return {"K_N_per_mm": self.K_N_per_mm, "B_N_s_per_mm": self.B_N_s_per_mm,
                "vaf": self.vaf, "band_hz": list(self.band_hz),
                "gain_error_rel": self.gain_error_rel,
                "phase_error_deg": self.phase_error_deg,
                "mean_coherence_sq": self.mean_coherence_sq}


def spectra(x: np.ndarray, y: np.ndarray, fs_hz: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(f in Hz, H = Gyx/Gxx, coherence^2) by Welch (Hamming, 8 segments, 50 % overlap)."""
    from scipy.signal import csd, welch

    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    nper = int(2 * len(x) / (N_SEGMENTS + 1))
    kw = dict(fs=fs_hz, window="hamming", nperseg=nper, noverlap=nper // 2, detrend=False)
    f, gxx = welch(x, **kw)
    _, gyy = welch(y, **kw)
    _, gxy = csd(x, y, **kw)  # scipy: conj(X) Y, i.e. the cross spectrum from x to y
    with np.errstate(divide="ignore", invalid="ignore"):
        H = gxy / gxx
        coh = np.abs(gxy) ** 2 / (gxx * gyy)
    return f, H, np.nan_to_num(coh)


def band(f: np.ndarray, coh: np.ndarray, bandwidth_hz: float,
         low_hz: float = BAND_LOW_HZ, threshold: float = COHERENCE_SQ_THRESHOLD
         ) -> np.ndarray:
    """Indices of the band [low_hz, bandwidth_hz], shrunk at its ends where coherence^2 is
    below threshold (empty if nothing is coherent)."""
    idx = np.flatnonzero((f >= low_hz) & (f <= bandwidth_hz))
    while idx.size and coh[idx[0]] < threshold:
        idx = idx[1:]
    while idx.size and coh[idx[-1]] < threshold:
        idx = idx[:-1]
    return idx


def fit_spring_damper(f: np.ndarray, H: np.ndarray) -> tuple[float, float]:
    """(K, B) of H = K + i w B by least squares over the given frequencies."""
    w = 2 * np.pi * f
    K = float(np.mean(H.real))
    B = float(np.sum(w * H.imag) / np.sum(w * w))
    return K, B


def identify(x_mm: np.ndarray, y_N: np.ndarray, dxdt_mm_per_s: np.ndarray, fs_hz: float,
             bandwidth_hz: float) -> Impedance:
    """The :class:`Impedance` of one trial (see the module doc)."""
    f, H, coh = spectra(x_mm, y_N, fs_hz)
    idx = band(f, coh, bandwidth_hz)
    if idx.size < 2:
        nan = float("nan")
        return Impedance(nan, nan, nan, (nan, nan), nan, nan,
                         float(np.mean(coh[(f >= BAND_LOW_HZ) & (f <= bandwidth_hz)])),
                         f, H, coh)
    fb, Hb = f[idx], H[idx]
    K, B = fit_spring_damper(fb, Hb)
    model = K + 1j * 2 * np.pi * fb * B
    gain_err = float(np.sqrt(np.mean((np.abs(Hb) / np.abs(model) - 1.0) ** 2)))
    phase_err = float(np.degrees(np.sqrt(np.mean(np.angle(Hb / model) ** 2))))
    resid = y_N - K * x_mm - B * dxdt_mm_per_s
    vy = float(np.var(y_N))
    vaf = 1.0 - float(np.var(resid)) / vy if vy > 0 else float("nan")
    return Impedance(K, B, vaf, (float(fb[0]), float(fb[-1])), gain_err, phase_err,
                     float(np.mean(coh[idx])), f, H, coh)
