"""Calcium activation: thin-filament on/off kinetics driving the activated fraction.

Units: calcium concentration in mol/L (M), rates in M^-1 s^-1 and s^-1, time s.

The fraction of activated actin sites f (the model's ``f_act``) follows

    df/dt = k_on [Ca] (1 - f) - k_off f

with the published defaults k_on = 1e6 M^-1 s^-1 and k_off = 20 s^-1. With
[Ca] held over a step of length dt the equation is linear with constant
coefficients, so each step uses its exact solution

    k = k_on [Ca] + k_off,   f_inf = k_on [Ca] / k,
    f <- f_inf + (f - f_inf) exp(-k dt),

unconditionally stable, never leaving [0, 1]. The steady state is
f_inf = [Ca] / ([Ca] + K_d) with K_d = k_off / k_on = 20 uM (pCa 4.7) for the
defaults; the time constant of a step is 1 / (k_on [Ca] + k_off).

:class:`CalciumActivation` is the bare kinetics (compose it with any mode:
pass its ``f_act`` to :class:`HalfSarcomere`, :class:`MuscleTendonUnit` or the
force-controlled half-sarcomere); :class:`CalciumActivatedHalfSarcomere` is
the ready-made pairing. Order within one step: the activation is advanced over
dt first, and the model step then applies the activation at the step's end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import validation as check
from .model import HalfSarcomere, ModelInputError, StepResult
from .params import HalfSarcomereParams, ParameterError

__all__ = [
    "ActivationStepResult", "CalciumActivatedHalfSarcomere", "CalciumActivation",
    "CalciumStepResult", "DEFAULT_K_OFF_PER_S", "DEFAULT_K_ON_PER_M_PER_S",
    "calcium_from_pCa", "pCa_from_calcium", "run_calcium_steps",
]

#: Published default calcium on-rate, M^-1 s^-1.
DEFAULT_K_ON_PER_M_PER_S = 1e6
#: Published default calcium off-rate, s^-1.
DEFAULT_K_OFF_PER_S = 20.0


def calcium_from_pCa(pCa: float) -> float:
    """[Ca] in mol/L from pCa = -log10([Ca] / (1 mol/L))."""
    return 10.0 ** (-float(pCa))


def pCa_from_calcium(calcium_M: float) -> float:
    """pCa (dimensionless) of a calcium concentration in mol/L (> 0)."""
    return -math.log10(float(calcium_M))


@dataclass(frozen=True)
class ActivationStepResult:
    """One activation step.

    Attributes:
        time_s: time after the step, s.
        f_act: activated fraction after the step (0..1).
        calcium_M: the calcium concentration held during the step, mol/L.
        f_act_steady: the steady state at this calcium, k_on Ca / (k_on Ca + k_off).
        time_constant_s: 1 / (k_on Ca + k_off), s (inf when both are 0).
    """

    time_s: float
    f_act: float
    calcium_M: float
    f_act_steady: float
    time_constant_s: float


class CalciumActivation:
    """First-order thin-filament activation by calcium (exact update per step).

    Args:
        k_on_per_M_per_s: calcium binding rate constant, M^-1 s^-1 (> 0).
        k_off_per_s: calcium release rate, s^-1 (>= 0).
        initial_f_act: activated fraction at rest, 0..1 (default 0).
    """

    def __init__(self, k_on_per_M_per_s: float = DEFAULT_K_ON_PER_M_PER_S,
                 k_off_per_s: float = DEFAULT_K_OFF_PER_S, initial_f_act: float = 0.0) -> None:
        for name, v, positive in (("k_on_per_M_per_s", k_on_per_M_per_s, True),
                                  ("k_off_per_s", k_off_per_s, False)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0 or (positive and v == 0):
                raise ParameterError(
                    f"{name}={v!r} must be a finite number {'> 0' if positive else '>= 0'}")
        if not (isinstance(initial_f_act, (int, float)) and 0.0 <= initial_f_act <= 1.0):
            raise ParameterError(f"initial_f_act={initial_f_act!r} must be in [0, 1]")
        self.k_on_per_M_per_s = float(k_on_per_M_per_s)
        self.k_off_per_s = float(k_off_per_s)
        self.initial_f_act = float(initial_f_act)
        self.reset()

    @property
    def dissociation_constant_M(self) -> float:
        """K_d = k_off / k_on, mol/L: the calcium of half activation at steady state."""
        return self.k_off_per_s / self.k_on_per_M_per_s

    @property
    def f_act(self) -> float:
        """The present activated fraction (0..1)."""
        return self._f

    @property
    def time_s(self) -> float:
        """Time since reset, s."""
        return self._t

    def steady_state(self, calcium_M: float | np.ndarray) -> float | np.ndarray:
        """Steady activated fraction k_on Ca / (k_on Ca + k_off) at calcium (mol/L)."""
        kc = self.k_on_per_M_per_s * np.asarray(calcium_M, dtype=float)
        out = kc / (kc + self.k_off_per_s)
        return float(out) if np.ndim(out) == 0 else out

    def reset(self, f_act: float | None = None) -> None:
        """Back to the initial (or given, 0..1) activated fraction at time 0."""
        f = self.initial_f_act if f_act is None else float(f_act)
        if not 0.0 <= f <= 1.0:
            raise ParameterError(f"f_act={f_act!r} must be in [0, 1]")
        self._f = f
        self._t = 0.0

    def get_state(self) -> dict[str, Any]:
        """A state :meth:`set_state` restores bit-identically."""
        return {"f_act": self._f, "time_s": self._t}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""
        f = float(state["f_act"])
        if not 0.0 <= f <= 1.0:
            raise ModelInputError(f"state f_act={f!r} must be in [0, 1]")
        self._f = f
        self._t = float(state["time_s"])

    def step(self, dt_s: float, calcium_M: float) -> ActivationStepResult:
        """Advance by dt_s (s) with calcium held at calcium_M (mol/L, finite, >= 0)."""
        dt = check.time_step_s(dt_s)
        ca = check.concentration_M(calcium_M, "calcium_M")
        kc = self.k_on_per_M_per_s * ca
        k = kc + self.k_off_per_s
        if k > 0:
            f_inf = kc / k
            f = f_inf + (self._f - f_inf) * math.exp(-k * dt)
            tau = 1.0 / k
        else:  # no calcium and no off-rate: nothing changes
            f_inf, f, tau = self._f, self._f, math.inf
        self._f = min(1.0, max(0.0, f))
        self._t += dt
        return ActivationStepResult(self._t, self._f, ca, f_inf, tau)


@dataclass(frozen=True)
class CalciumStepResult:
    """One step of a calcium-activated half-sarcomere.

    Attributes:
        calcium_M: calcium concentration held during the step, mol/L.
        f_act: activated fraction applied to the model (at the step's end).
        f_act_steady: steady activation at this calcium.
        model: the half-sarcomere's :class:`StepResult` (force N m^-2, lengths nm, ...).
    """

    calcium_M: float
    f_act: float
    f_act_steady: float
    model: StepResult

    @property
    def force(self) -> float:
        """Total force, N m^-2."""
        return self.model.force


class CalciumActivatedHalfSarcomere:
    """A half-sarcomere whose activation input is calcium (mol/L).

    Args:
        params: half-sarcomere parameters or preset name.
        initial_length_nm: resting length, nm (default L0).
        activation: a :class:`CalciumActivation` (default: published rates).
        backend: model backend.
    """

    def __init__(self, params: HalfSarcomereParams | str = "thesis",
                 initial_length_nm: float | None = None,
                 activation: CalciumActivation | None = None, backend: str = "auto") -> None:
        self.model = HalfSarcomere(params, initial_length_nm, backend=backend)
        self.activation = activation if activation is not None else CalciumActivation()

    def reset(self, length_nm: float | None = None) -> None:
        """Model and activation back to rest (length nm)."""
        self.model.reset(length_nm)
        self.activation.reset()

    def get_state(self) -> dict[str, Any]:
        """A state :meth:`set_state` restores bit-identically."""
        return {"model": self.model.get_state(), "activation": self.activation.get_state()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""
        self.model.set_state(state["model"])
        self.activation.set_state(state["activation"])

    def step(self, dt_s: float, calcium_M: float, cmd_length_nm: float) -> CalciumStepResult:
        """Advance by dt_s (s) at calcium_M (mol/L) with the length command (nm)."""
        saved = self.activation.get_state()
        a = self.activation.step(dt_s, calcium_M)
        try:
            r = self.model.step(float(dt_s), a.f_act, float(cmd_length_nm))
        except (ModelInputError, TypeError, ValueError):
            self.activation.set_state(saved)
            raise
        return CalciumStepResult(a.calcium_M, a.f_act, a.f_act_steady, r)


def run_calcium_steps(params: HalfSarcomereParams | str = "thesis",
                      calcium_levels_M: tuple[float, ...] = (2e-6, 1e-5, 2e-5, 1e-4),
                      on_s: float = 1.0, off_s: float = 0.5, dt_s: float = 1e-3,
                      activation: CalciumActivation | None = None,
                      backend: str = "auto") -> dict[str, Any]:
    """Isometric calcium steps at L0: calcium jumps from 0 to each level for on_s, then 0.

    Returns:
        dict with ``t_s`` (s), ``calcium_M`` (levels), ``f_act`` and ``force_N_per_m2``
        traces (T x levels), ``f_act_steady`` (predicted steady activation) and
        ``force_direct_N_per_m2`` (force at the end of on_s under direct activation at
        the steady f_act, for comparison).
    """
    act = activation if activation is not None else CalciumActivation()
    n_on, n_off = int(round(on_s / dt_s)), int(round(off_s / dt_s))
    T = n_on + n_off
    levels = np.asarray(calcium_levels_M, dtype=float)
    f = np.empty((T, levels.size))
    F = np.empty((T, levels.size))
    direct = np.empty(levels.size)
    for j, ca in enumerate(levels):
        m = CalciumActivatedHalfSarcomere(
            params, None, CalciumActivation(act.k_on_per_M_per_s, act.k_off_per_s), backend)
        L0 = m.model.params.optimal_length_nm
        for k in range(T):
            r = m.step(dt_s, ca if k < n_on else 0.0, L0)
            f[k, j], F[k, j] = r.f_act, r.force
        hs = HalfSarcomere(params, None, backend=backend)
        fss = act.steady_state(ca)
        for _ in range(n_on):
            rd = hs.step(dt_s, fss, L0)
        direct[j] = rd.force
    return {"t_s": (np.arange(T) + 1) * dt_s, "calcium_M": levels, "f_act": f,
            "force_N_per_m2": F, "f_act_steady": act.steady_state(levels),
            "force_direct_N_per_m2": direct, "on_s": on_s}
