"""Muscle-tendon unit: the half-sarcomere fibre in series with an elastic tendon.

Units: MTU, fibre and tendon lengths in m, half-sarcomere lengths in nm, forces
in N, stress in N m^-2, time in s.

The fibre is ``n_half_sarcomeres_in_series`` identical half-sarcomeres (one
:class:`HalfSarcomere` model) of cross-sectional area ``cross_section_area_m2``:

    fibre length  L_F = n_hs * hs_length_nm * 1e-9          (m)
    fibre force   F_F = stress * area                        (N)
    tendon length L_T = L_MTU - L_F                          (m)
    tendon force  F_T = tendon curve (0 when L_T <= slack length)

The input of each step is the MTU length. The step solves the force balance
F_F = F_T over the half-sarcomere command c (nm): each trial restores the
model's saved state (``set_state``) and runs one model step to c; the residual
R(c) = F_F(c) - F_T(L_MTU - L_F(c)) rises with c (a longer fibre bears more
force, its tendon less), so it is bracketed from a Newton guess made with the
present stiffnesses and narrowed by Illinois false position
(:func:`xbridge_ros.core.force_control.solve_increasing`). Usually 2-4 trials.

Slack. In series both members carry the same force, so "fibre slack while the
tendon is taut" cannot persist: a fibre at zero force means a tendon at zero
force, i.e. at or below its slack length. When the MTU shortens faster than the
fibre can follow, the stretched tendon recoils first (force falls, the fibre
stays taut); only when the tendon reaches its slack length does the fibre fall
slack too. Both then carry zero force, the fibre shortens at its own unloaded
rate (MODEL_SPEC "Slack"), and the tendon takes up the rest of the MTU length
below its slack length (it buckles; ``tendon_slack``). When both forces are
exactly zero over a range of c (a resting fibre without passive force and a
slack tendon) the fibre keeps its length. Without a tendon (``tendon=None``)
the command is c = L_MTU * 1e9 / n_hs and the outputs are exactly those of the
bare half-sarcomere (bit-identical).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import validation as check
from .force_control import (
    DEFAULT_ATOL_N_PER_M2,
    DEFAULT_RTOL,
    passive_slope_N_per_m2_per_nm,
    solve_increasing,
)
from .model import HalfSarcomere, ModelInputError
from .params import HalfSarcomereParams, ParameterError, preset

_new_object = object.__new__
_set_attr = object.__setattr__

__all__ = [
    "DEGROOTE_C1", "DEGROOTE_C2", "DEGROOTE_C3", "ISOMETRIC_STRESS_N_PER_M2",
    "MuscleTendonStepResult", "MuscleTendonUnit", "TENDON_KINDS", "TendonParams",
]

#: Tendon curves: ``"linear"`` spring, ``"degroote2016"`` exponential (De Groote et al. 2016).
TENDON_KINDS = ("linear", "degroote2016")
#: De Groote, Kinney, Rao & Fregly 2016 tendon curve constants (paper values):
#: f_T = c1 exp(kT (l_T / l_s - c2)) - c3, kT = ln((1 + c3) / c1) / strain_at_F_max.
DEGROOTE_C1 = 0.2
DEGROOTE_C2 = 1.0
DEGROOTE_C3 = 0.2
#: Isometric stress of the thesis preset at L0 and full activation, N m^-2 (MODEL_SPEC).
ISOMETRIC_STRESS_N_PER_M2 = 1.62e5


@dataclass(frozen=True)
class TendonParams:
    """A series elastic tendon (units in every name).

    Attributes:
        kind: ``"linear"``: F = stiffness_N_per_m * (L - slack_length_m) above slack;
            ``"degroote2016"``: F = max_isometric_force_N * (c1 exp(kT (L/L_s - 1)) - c3),
            c1 = c3 = 0.2, kT = ln(6) / strain_at_max_isometric_force (35 in the
            paper's text corresponds to a strain of 0.0512); zero at and below slack.
        slack_length_m: tendon slack length L_s, m.
        max_isometric_force_N: the force at which the strain is
            ``strain_at_max_isometric_force``, N (the muscle's maximum isometric force).
        strain_at_max_isometric_force: tendon strain (L - L_s) / L_s at that force
            (0.049 is OpenSim's default).
        stiffness_N_per_m: linear stiffness, N m^-1; for ``"linear"``, None means
            max_isometric_force_N / (strain_at_max_isometric_force * slack_length_m).
    """

    kind: str = "degroote2016"
    slack_length_m: float = 0.01
    max_isometric_force_N: float = 1.62
    strain_at_max_isometric_force: float = 0.049
    stiffness_N_per_m: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in TENDON_KINDS:
            raise ParameterError(
                f"tendon kind={self.kind!r} is not one of {', '.join(TENDON_KINDS)}")
        for name in ("slack_length_m", "max_isometric_force_N",
                     "strain_at_max_isometric_force"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) \
                    or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"tendon {name}={v!r} must be a finite number > 0")
        k = self.stiffness_N_per_m
        if k is not None and (isinstance(k, bool) or not isinstance(k, (int, float))
                              or not math.isfinite(k) or k <= 0):
            raise ParameterError(f"tendon stiffness_N_per_m={k!r} must be > 0 N/m")

    @classmethod
    def linear(cls, slack_length_m: float, stiffness_N_per_m: float) -> TendonParams:
        """A linear tendon of a given slack length (m) and stiffness (N m^-1)."""
        return cls(kind="linear", slack_length_m=slack_length_m,
                   stiffness_N_per_m=stiffness_N_per_m)

    @classmethod
    def degroote2016(cls, slack_length_m: float, max_isometric_force_N: float,
                     strain_at_max_isometric_force: float = 0.049) -> TendonParams:
        """The De Groote-Fregly 2016 exponential tendon (slack m, force N, strain)."""
        return cls(kind="degroote2016", slack_length_m=slack_length_m,
                   max_isometric_force_N=max_isometric_force_N,
                   strain_at_max_isometric_force=strain_at_max_isometric_force)

    def replace(self, **changes: Any) -> TendonParams:
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    @property
    def k_linear_N_per_m(self) -> float:
        """The linear stiffness, N m^-1 (also defined for the exponential curve: its chord)."""
        if self.stiffness_N_per_m is not None:
            return float(self.stiffness_N_per_m)
        return self.max_isometric_force_N / (self.strain_at_max_isometric_force
                                             * self.slack_length_m)

    @property
    def kT(self) -> float:
        """Exponential shape factor of the De Groote curve (dimensionless)."""
        return math.log((1.0 + DEGROOTE_C3) / DEGROOTE_C1) / self.strain_at_max_isometric_force

    def force_N(self, length_m: float) -> float:
        """Tendon force at a tendon length, N (0 at and below the slack length)."""
        d = length_m - self.slack_length_m
        if d <= 0.0:
            return 0.0
        if self.kind == "linear":
            return self.k_linear_N_per_m * d
        f = DEGROOTE_C1 * math.exp(self.kT * d / self.slack_length_m) - DEGROOTE_C3
        return self.max_isometric_force_N * f

    def stiffness_at_N_per_m(self, length_m: float) -> float:
        """dF/dL at a tendon length, N m^-1 (the value just above slack at slack)."""
        d = max(0.0, length_m - self.slack_length_m)
        if self.kind == "linear":
            return self.k_linear_N_per_m
        return (self.max_isometric_force_N * DEGROOTE_C1 * self.kT / self.slack_length_m
                * math.exp(self.kT * d / self.slack_length_m))

    def length_at_force_m(self, force_N: float) -> float:
        """Inverse curve: the tendon length bearing force_N (>= 0), m."""
        if force_N <= 0.0:
            return self.slack_length_m
        if self.kind == "linear":
            return self.slack_length_m + force_N / self.k_linear_N_per_m
        f = force_N / self.max_isometric_force_N
        return self.slack_length_m * (
            1.0 + math.log((f + DEGROOTE_C3) / DEGROOTE_C1) / self.kT)

    def energy_J(self, length_m: float) -> float:
        """Elastic energy stored at a tendon length, J."""
        d = length_m - self.slack_length_m
        if d <= 0.0:
            return 0.0
        if self.kind == "linear":
            return 0.5 * self.k_linear_N_per_m * d * d
        Ls, kT = self.slack_length_m, self.kT
        return self.max_isometric_force_N * (
            DEGROOTE_C1 * Ls / kT * math.expm1(kT * d / Ls) - DEGROOTE_C3 * d)


@dataclass(frozen=True)
class MuscleTendonStepResult:
    """Outputs of one muscle-tendon step.

    Attributes:
        time_s: model time after the step, s.
        force_N: the MTU force, N: the tendon force (with a tendon) or the fibre
            force (without).
        fiber_force_N: fibre force (stress * area), N.
        tendon_force_N: tendon force, N (= fiber_force_N without a tendon).
        residual_N: fiber_force_N - tendon_force_N, the force-balance error, N.
        stress_N_per_m2: fibre stress, N m^-2.
        force_active_N: cross-bridge force, N.
        force_passive_N: passive fibre force, N.
        force_active_N_per_m2: cross-bridge stress, N m^-2.
        force_passive_N_per_m2: passive stress, N m^-2.
        mtu_length_m: the commanded MTU length, m.
        fiber_length_m: n_hs * hs_length, m.
        tendon_length_m: mtu_length_m - fiber_length_m, m (0 without a tendon).
        tendon_strain: (tendon length - slack) / slack (0 without a tendon).
        hs_length_nm: half-sarcomere length, nm.
        hs_cmd_length_nm: the half-sarcomere command the solver chose, nm.
        f_bound: fraction of heads bound.
        f_overlap: filament overlap fraction.
        f_act: activation applied (fraction).
        fiber_slack: the half-sarcomere step was slack (length differs from command).
        tendon_slack: tendon at or below its slack length (zero tendon force).
        converged: |residual_N| within tolerance.
        n_trials: model steps run by the solver (1 without a tendon).
    """

    time_s: float
    force_N: float
    fiber_force_N: float
    tendon_force_N: float
    residual_N: float
    stress_N_per_m2: float
    force_active_N: float
    force_passive_N: float
    force_active_N_per_m2: float
    force_passive_N_per_m2: float
    mtu_length_m: float
    fiber_length_m: float
    tendon_length_m: float
    tendon_strain: float
    hs_length_nm: float
    hs_cmd_length_nm: float
    f_bound: float
    f_overlap: float
    f_act: float
    fiber_slack: bool
    tendon_slack: bool
    converged: bool
    n_trials: int


class MuscleTendonUnit:
    """A fibre of half-sarcomeres in series with a tendon; the input is the MTU length.

    Args:
        hs_params: half-sarcomere :class:`HalfSarcomereParams` or preset name.
        tendon: a :class:`TendonParams`, or None for no tendon (the bare fibre).
        n_half_sarcomeres_in_series: n_hs (> 0; may be non-integer for scaling).
        cross_section_area_m2: fibre cross-sectional area, m^2.
        initial_hs_length_nm: resting half-sarcomere length, nm (default L0).
        rtol: relative force tolerance of the balance (of the tendon force).
        atol_N: absolute force tolerance, N (default 1e-4 N m^-2 * area).
        backend: model backend.

    :attr:`rest_mtu_length_m` is the MTU length with the fibre at its resting
    length and the tendon just at slack.
    """

    def __init__(self, hs_params: HalfSarcomereParams | str = "thesis",
                 tendon: TendonParams | None = None,
                 n_half_sarcomeres_in_series: float = 1.0,
                 cross_section_area_m2: float = 1.0,
                 initial_hs_length_nm: float | None = None, rtol: float = DEFAULT_RTOL,
                 atol_N: float | None = None, backend: str = "auto") -> None:
        p = preset(hs_params) if isinstance(hs_params, str) else hs_params
        if not isinstance(p, HalfSarcomereParams):
            raise ParameterError(f"hs_params={hs_params!r} is not a parameter set or preset")
        if tendon is not None and not isinstance(tendon, TendonParams):
            raise ParameterError(f"tendon={tendon!r} is not a TendonParams or None")
        for name, v in (("n_half_sarcomeres_in_series", n_half_sarcomeres_in_series),
                        ("cross_section_area_m2", cross_section_area_m2)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) \
                    or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"{name}={v!r} must be a finite number > 0")
        self._p = p
        self.tendon = tendon
        self.n_hs = float(n_half_sarcomeres_in_series)
        self.area_m2 = float(cross_section_area_m2)
        self.rtol = float(rtol)
        self.atol_N = float(DEFAULT_ATOL_N_PER_M2 * self.area_m2 if atol_N is None else atol_N)
        if not (self.rtol >= 0 and self.atol_N > 0):
            raise ParameterError("rtol must be >= 0 and atol_N > 0")
        self.model = HalfSarcomere(p, initial_hs_length_nm, backend=backend)
        self._max_stretch_nm = 0.5 * (p.x_max_nm - p.x_min_nm) / p.compliance_factor
        self._k_bridge = p.force_per_nm_N_per_m2 * p.compliance_factor
        self._nm_to_m = self.n_hs * 1e-9
        self._last: MuscleTendonStepResult | None = None

    # ------------------------------------------------------------- accessors
    @property
    def params(self) -> HalfSarcomereParams:
        """The half-sarcomere parameter set."""
        return self._p

    @property
    def fiber_length_m(self) -> float:
        """Current fibre length n_hs * hs_length, m."""
        return self.model.hs_length_nm * self._nm_to_m

    @property
    def rest_mtu_length_m(self) -> float:
        """MTU length with the fibre at its present length and the tendon at slack, m."""
        return self.fiber_length_m + (self.tendon.slack_length_m if self.tendon else 0.0)

    @property
    def last(self) -> MuscleTendonStepResult | None:
        """The last step's result (None after reset)."""
        return self._last

    def hs_command_for(self, mtu_length_m: float) -> float:
        """Without a tendon: the half-sarcomere command of an MTU length, nm."""
        return mtu_length_m * 1e9 / self.n_hs

    def reset(self, hs_length_nm: float | None = None) -> None:
        """Back to rest (no heads bound, activation 0, time 0) at the initial or given nm."""
        self.model.reset(hs_length_nm)
        self._last = None

    def get_state(self) -> dict[str, Any]:
        """A state :meth:`set_state` restores bit-identically."""
        return {"model": self.model.get_state(), "last": self._last}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""
        self.model.set_state(state["model"])
        self._last = state["last"]

    # ------------------------------------------------------------------- step
    def step(self, dt_s: float, f_act: float, mtu_length_m: float) -> MuscleTendonStepResult:
        """Advance by dt_s (s) at activation f_act (0..1) with the MTU at mtu_length_m (m).

        Invalid input raises :class:`ModelInputError` and leaves the state untouched.
        """
        dt = check.time_step_s(dt_s)
        fa = check.fraction(f_act, "f_act")
        Lm = check.length(mtu_length_m, "mtu_length_m", unit="m")
        model, A, to_m = self.model, self.area_m2, self._nm_to_m
        tendon = self.tendon
        if tendon is None:
            out = self._rigid_result(model.step(dt, fa, Lm * 1e9 / self.n_hs), Lm)
            self._last = out
            return out
        saved = model.get_state()
        L = float(saved["hs_length_nm"][0])
        last = model.last
        # stiffnesses per nm of half-sarcomere command, N nm^-1
        k_f = (self._k_bridge * last.f_bound + passive_slope_N_per_m2_per_nm(self._p, L)) * A
        LT_now = Lm - L * to_m
        k_t = tendon.stiffness_at_N_per_m(LT_now) * to_m if LT_now > tendon.slack_length_m \
            else 0.0
        R_now = last.force * A - tendon.force_N(LT_now)
        slope = k_f + k_t if k_f + k_t > 0 else tendon.stiffness_at_N_per_m(
            tendon.slack_length_m) * to_m
        x0 = L - R_now / slope
        lo = self._p.min_length_nm
        hi = max(lo, min(L + self._max_stretch_nm, Lm * 1e9 / self.n_hs))
        holder: list[Any] = [None, 0.0]
        first = [True]

        def trial(c: float) -> float:
            if not first[0]:
                model.set_state(saved)
            first[0] = False
            r = model.step(dt, fa, float(c))
            FT = tendon.force_N(Lm - r.hs_length * to_m)
            holder[0], holder[1] = r, FT
            return r.force * A - FT

        # accept when the residual is within tolerance of the tendon force; the
        # tolerance uses the present tendon force as its scale
        tol = self.atol_N + self.rtol * abs(tendon.force_N(LT_now) if LT_now > 0 else 0.0)
        res = solve_increasing(trial, x0, slope, lo, hi, tol)
        r, FT = holder
        LF = r.hs_length * to_m
        LT = Lm - LF
        Ff = r.force * A
        out = MuscleTendonStepResult(
            time_s=r.time_s, force_N=FT, fiber_force_N=Ff, tendon_force_N=FT,
            residual_N=Ff - FT, stress_N_per_m2=r.force, force_active_N=r.force_active * A,
            force_passive_N=r.force_passive * A,
            force_active_N_per_m2=r.force_active,
            force_passive_N_per_m2=r.force_passive, mtu_length_m=Lm, fiber_length_m=LF,
            tendon_length_m=LT, tendon_strain=(LT - tendon.slack_length_m)
            / tendon.slack_length_m, hs_length_nm=r.hs_length, hs_cmd_length_nm=r.cmd_length,
            f_bound=r.f_bound, f_overlap=r.f_overlap, f_act=r.f_act, fiber_slack=r.slack,
            tendon_slack=LT <= tendon.slack_length_m,
            converged=abs(Ff - FT) <= self.atol_N + self.rtol * abs(FT) or res.converged,
            n_trials=res.n_trials)
        self._last = out
        return out

    def _rigid_result(self, r: Any, Lm: float) -> MuscleTendonStepResult:
        """The result of a fibre step r (a StepResult) without a tendon at MTU length Lm (m)."""
        A = self.area_m2
        F = r.force * A
        out = _new_object(MuscleTendonStepResult)  # the frozen dataclass without __init__
        _set_attr(out, "__dict__", dict(
            time_s=r.time_s, force_N=F, fiber_force_N=F, tendon_force_N=F,
            residual_N=0.0, stress_N_per_m2=r.force, force_active_N=r.force_active * A,
            force_passive_N=r.force_passive * A,
            force_active_N_per_m2=r.force_active,
            force_passive_N_per_m2=r.force_passive, mtu_length_m=Lm,
            fiber_length_m=r.hs_length * self._nm_to_m, tendon_length_m=0.0,
            tendon_strain=0.0, hs_length_nm=r.hs_length, hs_cmd_length_nm=r.cmd_length,
            f_bound=r.f_bound, f_overlap=r.f_overlap, f_act=r.f_act, fiber_slack=r.slack,
            tendon_slack=False, converged=True, n_trials=1))
        return out

    def run_held(self, dt_s: float, f_act: float, mtu_length_m: float, n_steps: int
                 ) -> tuple[MuscleTendonStepResult, np.ndarray]:
        """n_steps steps of dt_s (s) with f_act and mtu_length_m (m) held, without a tendon.

        Returns (the last step's result, the half-sarcomere length after each step, nm,
        shape (n_steps,)): bit-identical to n_steps calls of :meth:`step`, final state
        included (the fibre runs as one :meth:`HalfSarcomere.run_held`). With a tendon (each
        step's force balance starts from the last) call :meth:`step`: ValueError. Invalid
        input raises :class:`ModelInputError` before the first step.
        """
        if self.tendon is not None:
            raise ValueError("run_held runs an MTU without a tendon; step a tendon's MTU")
        n = int(n_steps)
        if n < 1:
            raise ModelInputError(f"n_steps={n_steps!r} must be >= 1")
        dt = check.time_step_s(dt_s)
        fa = check.fraction(f_act, "f_act")
        Lm = check.length(mtu_length_m, "mtu_length_m", unit="m")
        r, lengths = self.model.run_held(dt, fa, Lm * 1e9 / self.n_hs, n)
        out = self._rigid_result(r, Lm)
        self._last = out
        return out, lengths
