"""The experiments' inputs: path-length change and excitation against time (SI units).

A :class:`Protocol` is one trial: the change of musculotendon path length from its start
(m) and its velocity (m/s) as functions of time (vectorised), and the excitation (0..1,
piecewise constant). Models sample it at their own time step; the activation follows the
excitation through the same first-order dynamics for every model
(:func:`activation_series`: time constants 10 ms up, 40 ms down, MuJoCo's defaults), or is
held at a constant level from the start (``hold_activation``: the impedance experiments).

* :func:`kirsch_waveform` -- Kirsch, Boskov & Rymer 1994: 2048 samples at 333 Hz of white
  Gaussian noise (numpy's default_rng with a fixed seed; the VEXAT scripts use MATLAB's
  twister seed 0, so the realisation differs, the statistics do not), the first and last
  200 samples zero, the mean of the middle removed, a causal 2nd-order Butterworth
  low-pass at the bandwidth, scaled to the peak amplitude. :func:`kirsch_protocol` plays
  it as a cubic spline (C2: a velocity for every model) after a settling hold.
* :func:`ramp_protocol` -- piecewise-linear path (ramps and holds) with stimulation on/off.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

KIRSCH_SAMPLE_RATE_HZ = 333.0
KIRSCH_SAMPLES = 2048
KIRSCH_PADDING = 200
KIRSCH_AMPLITUDES_MM = (0.4, 0.8, 1.6)
KIRSCH_BANDWIDTHS_HZ = (15.0, 35.0, 90.0)
TAU_ACTIVATION_S = 0.010
TAU_DEACTIVATION_S = 0.040


@dataclass
class Protocol:
    """One trial: path change (m) and velocity (m/s) of time, excitation intervals.

    Attributes:
        name: label.
        duration_s: length of the trial, s.
        path_m: t (s, array) -> path-length change from the start, m.
        velocity_m_per_s: t -> its time derivative, m/s.
        stim: (on_s, off_s, level) intervals of excitation; outside them 0.
        hold_activation: if not None, the activation is this constant from t = 0 (the model
            starts settled there; see settle_s) and ``stim`` is ignored.
        settle_s: a hold before t = 0 at the initial activation that models run first
            (unrecorded) to reach their steady state.
        fiber_length_norm0: fibre length at rest (tendon at slack), in l_opt.
        meta: what the experiment module needs to score the trial.
    """

    name: str
    duration_s: float
    path_m: Callable[[np.ndarray], np.ndarray]
    velocity_m_per_s: Callable[[np.ndarray], np.ndarray]
    stim: tuple[tuple[float, float, float], ...] = ()
    hold_activation: float | None = None
    settle_s: float = 0.0
    fiber_length_norm0: float = 1.0
    meta: dict = field(default_factory=dict)

    def excitation(self, t: np.ndarray) -> np.ndarray:
        """Excitation at times t (s)."""
        t = np.asarray(t, dtype=float)
        if self.hold_activation is not None:
            return np.full(t.shape, float(self.hold_activation))
        e = np.zeros(t.shape)
        for on, off, level in self.stim:
            e[(t >= on) & (t < off)] = level
        return e

    def activation(self, t: np.ndarray, dt_s: float) -> np.ndarray:
        """Activation on a uniform grid t (s) of step dt_s: first-order dynamics of the
        excitation (held constant when ``hold_activation`` is set)."""
        if self.hold_activation is not None:
            return np.full(np.shape(t), float(self.hold_activation))
        return activation_series(self.excitation(t), dt_s)


def activation_series(excitation: np.ndarray, dt_s: float, a0: float = 0.0,
                      tau_act_s: float = TAU_ACTIVATION_S,
                      tau_deact_s: float = TAU_DEACTIVATION_S) -> np.ndarray:
    """Activation of an excitation series: da/dt = (u - a) / tau, tau = tau_act when u > a
    else tau_deact; the exact update over each step with u held (never leaves [0, 1])."""
    u = np.asarray(excitation, dtype=float)
    out = np.empty_like(u)
    a = float(a0)
    up, down = np.exp(-dt_s / tau_act_s), np.exp(-dt_s / tau_deact_s)
    for k, uk in enumerate(u):
        d = up if uk > a else down
        a = uk + (a - uk) * d
        out[k] = a
    return out


def kirsch_waveform(amplitude_mm: float, bandwidth_hz: float, seed: int = 0,
                    sample_rate_hz: float = KIRSCH_SAMPLE_RATE_HZ,
                    n_samples: int = KIRSCH_SAMPLES, padding: int = KIRSCH_PADDING
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(t in s, path change in mm) of Kirsch's band-limited noise (see module doc)."""
    from scipy.signal import butter, lfilter

    if not (0 < bandwidth_hz < sample_rate_hz / 2):
        raise ValueError(f"bandwidth_hz={bandwidth_hz!r} must be in (0, {sample_rate_hz / 2})")
    if not amplitude_mm > 0:
        raise ValueError(f"amplitude_mm={amplitude_mm!r} must be > 0")
    x = np.random.default_rng(seed).standard_normal(n_samples)
    mid = slice(padding, n_samples - padding)
    x[mid] -= x[mid].mean()
    x[:padding] = 0.0
    x[n_samples - padding:] = 0.0
    b, a = butter(2, bandwidth_hz / (sample_rate_hz / 2))
    y = lfilter(b, a, x)
    y *= amplitude_mm / np.max(np.abs(y))
    return np.arange(n_samples) / sample_rate_hz, y


def kirsch_protocol(amplitude_mm: float, bandwidth_hz: float, activation: float,
                    seed: int = 0, settle_s: float = 0.5, n_samples: int = KIRSCH_SAMPLES,
                    padding: int = KIRSCH_PADDING) -> Protocol:
    """Kirsch's perturbation at a constant activation, played as a cubic spline (m)."""
    from scipy.interpolate import CubicSpline

    t, y_mm = kirsch_waveform(amplitude_mm, bandwidth_hz, seed, n_samples=n_samples,
                              padding=padding)
    spline = CubicSpline(t, y_mm * 1e-3, bc_type="clamped")
    deriv = spline.derivative()
    t_end = float(t[-1])

    def path(tt: np.ndarray) -> np.ndarray:
        tt = np.asarray(tt, dtype=float)
        return np.where((tt >= 0) & (tt <= t_end), spline(np.clip(tt, 0, t_end)), 0.0)

    def vel(tt: np.ndarray) -> np.ndarray:
        tt = np.asarray(tt, dtype=float)
        return np.where((tt >= 0) & (tt <= t_end), deriv(np.clip(tt, 0, t_end)), 0.0)

    return Protocol(name=f"{amplitude_mm:g}mm_{bandwidth_hz:g}Hz", duration_s=t_end,
                    path_m=path, velocity_m_per_s=vel, hold_activation=activation,
                    settle_s=settle_s,
                    meta={"amplitude_mm": amplitude_mm, "bandwidth_hz": bandwidth_hz,
                          "sample_times_s": t, "samples_mm": y_mm})


def piecewise_linear(times_s: list[float], values_m: list[float]
                     ) -> tuple[Callable, Callable]:
    """(path, velocity) of a piecewise-linear path through (times, values); held outside."""
    tk = np.asarray(times_s, dtype=float)
    vk = np.asarray(values_m, dtype=float)
    if np.any(np.diff(tk) <= 0):
        raise ValueError("piecewise_linear: times must increase")
    slopes = np.diff(vk) / np.diff(tk)

    def path(t: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(t, dtype=float), tk, vk)

    def vel(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        i = np.searchsorted(tk, t, side="right") - 1
        inside = (i >= 0) & (i < len(slopes))
        return np.where(inside, slopes[np.clip(i, 0, len(slopes) - 1)], 0.0)

    return path, vel


def ramp_protocol(name: str, start_m: float, end_m: float, ramp_start_s: float,
                  speed_m_per_s: float, duration_s: float,
                  stim: tuple[tuple[float, float, float], ...] = (),
                  fiber_length_norm0: float = 1.0, settle_s: float = 0.0,
                  hold_activation: float | None = None, meta: dict | None = None) -> Protocol:
    """Hold at start_m, ramp at speed_m_per_s (> 0) to end_m, hold (path change, m)."""
    if speed_m_per_s <= 0:
        raise ValueError(f"speed_m_per_s={speed_m_per_s!r} must be > 0")
    if end_m == start_m:
        path, vel = piecewise_linear([0.0, duration_s], [start_m, start_m])
        ramp_end = ramp_start_s
    else:
        ramp_end = ramp_start_s + abs(end_m - start_m) / speed_m_per_s
        path, vel = piecewise_linear([0.0, ramp_start_s, ramp_end, max(duration_s, ramp_end
                                                                        + 1e-6)],
                                     [start_m, start_m, end_m, end_m])
    m = {"ramp_start_s": ramp_start_s, "ramp_end_s": ramp_end, "start_m": start_m,
         "end_m": end_m, "speed_m_per_s": speed_m_per_s}
    m.update(meta or {})
    return Protocol(name=name, duration_s=duration_s, path_m=path, velocity_m_per_s=vel,
                    stim=stim, hold_activation=hold_activation, settle_s=settle_s,
                    fiber_length_norm0=fiber_length_norm0, meta=m)
