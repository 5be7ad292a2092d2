"""Force control of the half-sarcomere: the command is a force, the length follows.

Units: lengths nm, time s, force as stress N m^-2 (or N with a cross-sectional
area), velocities nm s^-1.

Each step of :class:`ForceControlledHalfSarcomere` finds the half-sarcomere
command length c (nm) at which one ordinary model step (:meth:`HalfSarcomere.step`
from the saved state) ends with total force F(c) equal to the commanded force.
F(c) rises with c (a longer end length stretches the bound bridges), so the
root of R(c) = F(c) - F_cmd is bracketed and narrowed by :func:`solve_increasing`:
every trial restores the saved state with ``set_state`` and runs one step; the
accepted trial is the last one run, so no extra step is needed.

Limits (documented in ``docs/extensions.md``):

* A command the fibre cannot bear even while it shortens freely (zero load,
  or any force below what a slack step leaves) ends as a slack step: the
  half-sarcomere shortens at its unloaded rate (MODEL_SPEC "Slack") and the
  force is ~0; ``converged`` is True when that force is within tolerance of
  the command, else the residual is reported.
* A command larger than the bridges can bear within one step (about nine times
  isometric with every bound head at the grid's end) makes the fibre give way:
  the length runs to ``max_length_nm`` (``at_length_limit``).
* The length never leaves [``min_length_nm``, ``max_length_nm``].

The module also holds the isotonic-release experiment
(:func:`run_isotonic_release`), the lab method of measuring force-velocity,
and the ramp method it is compared with (:func:`run_ramp_force_velocity`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import validation as check
from .model import HalfSarcomere
from .params import HalfSarcomereParams, ParameterError, preset

__all__ = [
    "DEFAULT_ATOL_N_PER_M2", "DEFAULT_RTOL", "ForceControlStepResult",
    "ForceControlledHalfSarcomere", "RootResult", "run_isotonic_release",
    "run_ramp_force_velocity", "solve_increasing",
]

#: Absolute force tolerance of the root searches, N m^-2 (1e-9 of ~1e5 N m^-2).
DEFAULT_ATOL_N_PER_M2 = 1e-4
#: Relative force tolerance of the root searches (of the target force).
DEFAULT_RTOL = 1e-9
#: Largest trial count of one root search.
MAX_TRIALS = 60


@dataclass(frozen=True)
class RootResult:
    """Outcome of :func:`solve_increasing`.

    Attributes:
        x: the accepted argument (the last one evaluated, so the trial's side
            effects belong to it).
        residual: the residual at x.
        n_trials: evaluations made.
        converged: |residual| <= tolerance.
        at_limit: x is a search limit and the residual there has not changed sign.
    """

    x: float
    residual: float
    n_trials: int
    converged: bool
    at_limit: bool


def solve_increasing(trial: Callable[[float], float], x0: float, slope: float, lo: float,
                     hi: float, tol: float, x_tol: float = 1e-14,
                     max_trials: int = MAX_TRIALS) -> RootResult:
    """Root of an increasing, continuous-ish residual by bracketing then Illinois.

    ``trial(x)`` returns the residual and may have side effects (it runs a model
    step); the returned ``x`` is always the last argument evaluated, so its side
    effects are the ones left in place (a final re-evaluation is made if needed).

    Args:
        trial: residual function, increasing in x.
        x0: first guess (e.g. a Newton prediction).
        slope: an estimate of d residual / dx (> 0) for the Newton and
            expansion steps; a non-positive value falls back to unit steps.
        lo: lower search limit for x.
        hi: upper search limit for x.
        tol: accept x when |residual| <= tol.
        x_tol: stop narrowing when the bracket is narrower than x_tol * max(1, |x|).
        max_trials: cap on evaluations.

    Returns:
        A :class:`RootResult`. When the residual keeps one sign up to a limit the
        limit is returned with ``at_limit``; where the residual jumps across zero
        (no exact root) the bracket end of smaller |residual| is returned.
    """
    n = 0

    def ev(x: float) -> float:
        nonlocal n
        n += 1
        return trial(x)

    x = min(max(x0, lo), hi)
    r = ev(x)
    if abs(r) <= tol:
        return RootResult(x, r, n, True, False)
    a = b = None  # a: residual < 0, b: residual > 0
    ra = rb = 0.0
    if r < 0:
        a, ra = x, r
    else:
        b, rb = x, r
    step = abs(r / slope) if slope > 0 else 1.0
    step = max(step, 10.0 * x_tol)
    # ---- expansion: Newton first, then growing steps, until the sign changes
    while a is None or b is None:
        if n >= max_trials:
            return RootResult(x, r, n, False, False)
        if b is None:  # need larger x
            if x >= hi:
                return RootResult(x, r, n, False, True)
            xn = min(hi, x + step)
        else:
            if x <= lo:
                return RootResult(x, r, n, False, True)
            xn = max(lo, x - step)
        rn = ev(xn)
        if abs(rn) <= tol:
            return RootResult(xn, rn, n, True, False)
        # secant extrapolation for the next step, at least doubling
        if rn != r and (rn - r) / (xn - x) > 0:
            guess = abs(rn * (xn - x) / (rn - r))
            step = max(2.0 * abs(xn - x), 1.5 * guess)
        else:
            step = 2.0 * max(abs(xn - x), step)
        x, r = xn, rn
        if r < 0:
            a, ra = x, r
        else:
            b, rb = x, r
    # ---- Illinois false position inside [a, b] (a < b or a > b both fine)
    side = 0
    last_x = x
    while n < max_trials and abs(b - a) > x_tol * max(1.0, abs(a)):
        c = (a * rb - b * ra) / (rb - ra)
        if not (min(a, b) < c < max(a, b)):
            c = 0.5 * (a + b)
        rc = ev(c)
        last_x = c
        if abs(rc) <= tol:
            return RootResult(c, rc, n, True, False)
        if rc < 0:
            a, ra = c, rc
            if side == -1:
                rb *= 0.5
            side = -1
        else:
            b, rb = c, rc
            if side == 1:
                ra *= 0.5
            side = 1
    # no point within tolerance (a jump across zero, or the trial cap): take the
    # bracket end of smaller true residual, re-running it if it was not the last
    best = a if abs(ra) <= abs(rb) else b
    if best != last_x:
        rbest = ev(best)
    else:
        rbest = ra if best == a else rb
    return RootResult(best, rbest, n, abs(rbest) <= tol, False)


@dataclass(frozen=True)
class ForceControlStepResult:
    """Outputs of one force-controlled step.

    Attributes:
        time_s: model time after the step, s.
        force_N_per_m2: total force (stress) after the step, N m^-2.
        force_active_N_per_m2: cross-bridge stress, N m^-2.
        force_passive_N_per_m2: passive stress incl. any offset, N m^-2.
        force_cmd_N_per_m2: the commanded stress, N m^-2.
        residual_N_per_m2: force_N_per_m2 - force_cmd_N_per_m2, N m^-2.
        force_N: force_N_per_m2 * cross-section area, N (nan without an area).
        hs_length_nm: half-sarcomere length after the step, nm.
        cmd_length_nm: the length command the search chose, nm.
        velocity_nm_per_s: (hs_length - previous hs_length) / dt, nm s^-1,
            positive = lengthening.
        shortening_velocity_nm_per_s: -velocity_nm_per_s (positive = shortening).
        f_bound: fraction of heads bound.
        f_overlap: filament overlap fraction.
        f_act: activation applied (fraction).
        slack: the model step was slack (length differs from its command).
        at_length_limit: the length is held at min_length_nm or max_length_nm
            and the force could not reach the command.
        converged: |residual| within tolerance.
        n_trials: model steps the search ran.
    """

    time_s: float
    force_N_per_m2: float
    force_active_N_per_m2: float
    force_passive_N_per_m2: float
    force_cmd_N_per_m2: float
    residual_N_per_m2: float
    force_N: float
    hs_length_nm: float
    cmd_length_nm: float
    velocity_nm_per_s: float
    shortening_velocity_nm_per_s: float
    f_bound: float
    f_overlap: float
    f_act: float
    slack: bool
    at_length_limit: bool
    converged: bool
    n_trials: int


def passive_slope_N_per_m2_per_nm(p: HalfSarcomereParams, length_nm: float) -> float:
    """d(passive stress)/dL of a parameter set at a length, N m^-2 nm^-1 (0 below the
    passive slack length, where there is no passive force)."""
    if length_nm <= p.passive_slack_length_nm:
        return 0.0
    if p.passive_mode == "linear":
        return p.k_passive_N_per_m2_per_nm
    if p.passive_mode == "exponential":
        return p.passive_sigma_N_per_m2 / p.passive_length_scale_nm * math.exp(
            min(50.0, (length_nm - p.passive_slack_length_nm) / p.passive_length_scale_nm))
    return 0.0


class ForceControlledHalfSarcomere:
    """A half-sarcomere whose input is a force; each step solves for the length.

    Args:
        params: a :class:`HalfSarcomereParams` or preset name (default ``"thesis"``).
        initial_length_nm: resting length, nm (default L0).
        cross_section_area_m2: optional area, m^2; with it :meth:`step_force_N`
            takes forces in N and results carry ``force_N``.
        min_length_nm: shortest length the search may choose, nm (default the
            model's ``min_length_nm``, 815 nm).
        max_length_nm: longest length, nm (default thin + thick filament, 1935 nm,
            where overlap ends).
        rtol: relative force tolerance of the search (of the command).
        atol_N_per_m2: absolute force tolerance, N m^-2.
        backend: model backend (``"auto"``, ``"numpy"``, ``"numba"``).

    The model is reachable as :attr:`model`; :meth:`step_length` runs an ordinary
    length-controlled step (to settle isometrically before a release).
    """

    def __init__(self, params: HalfSarcomereParams | str = "thesis",
                 initial_length_nm: float | None = None,
                 cross_section_area_m2: float | None = None,
                 min_length_nm: float | None = None, max_length_nm: float | None = None,
                 rtol: float = DEFAULT_RTOL, atol_N_per_m2: float = DEFAULT_ATOL_N_PER_M2,
                 backend: str = "auto") -> None:
        p = preset(params) if isinstance(params, str) else params
        if not isinstance(p, HalfSarcomereParams):
            raise ParameterError(f"params={params!r} is not a HalfSarcomereParams or preset")
        self._p = p
        self.model = HalfSarcomere(p, initial_length_nm, backend=backend)
        self.min_length_nm = float(p.min_length_nm if min_length_nm is None else min_length_nm)
        self.max_length_nm = float(p.thin_filament_nm + p.thick_filament_nm
                                   if max_length_nm is None else max_length_nm)
        if not (math.isfinite(self.min_length_nm) and math.isfinite(self.max_length_nm)
                and 0 < self.min_length_nm < self.max_length_nm):
            raise ParameterError(
                f"need 0 < min_length_nm={self.min_length_nm!r} < "
                f"max_length_nm={self.max_length_nm!r}")
        if cross_section_area_m2 is not None and not (
                math.isfinite(cross_section_area_m2) and cross_section_area_m2 > 0):
            raise ParameterError(
                f"cross_section_area_m2={cross_section_area_m2!r} must be > 0 m^2")
        self.cross_section_area_m2 = cross_section_area_m2
        if not (rtol >= 0 and atol_N_per_m2 > 0):
            raise ParameterError("rtol must be >= 0 and atol_N_per_m2 > 0")
        self.rtol = float(rtol)
        self.atol_N_per_m2 = float(atol_N_per_m2)
        # per-step stretch cap: beyond it every bound head would leave the grid
        self._max_stretch_nm = 0.5 * (p.x_max_nm - p.x_min_nm) / p.compliance_factor
        self._k_bridge = p.force_per_nm_N_per_m2 * p.compliance_factor
        self._last_velocity = 0.0
        self._last: ForceControlStepResult | None = None

    # ------------------------------------------------------------- accessors
    @property
    def params(self) -> HalfSarcomereParams:
        """The parameter set."""
        return self._p

    @property
    def hs_length_nm(self) -> float:
        """Current half-sarcomere length, nm."""
        return self.model.hs_length_nm

    @property
    def last(self) -> ForceControlStepResult | None:
        """The last force-controlled step's result (None after reset or a length step)."""
        return self._last

    def reset(self, length_nm: float | None = None) -> None:
        """Back to rest (no heads bound, activation 0, time 0), at the initial or given nm."""
        self.model.reset(length_nm)
        self._last_velocity = 0.0
        self._last = None

    def get_state(self) -> dict[str, Any]:
        """A state :meth:`set_state` restores bit-identically."""
        return {"model": self.model.get_state(), "last_velocity": self._last_velocity,
                "last": self._last}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""
        self.model.set_state(state["model"])
        self._last_velocity = float(state["last_velocity"])
        self._last = state["last"]

    # ------------------------------------------------------------------ steps
    def step_length(self, dt_s: float, f_act: float, cmd_length_nm: float):
        """An ordinary length-controlled step (nm), e.g. an isometric hold; a StepResult."""
        L_before = self.model.hs_length_nm
        r = self.model.step(float(dt_s), float(f_act), float(cmd_length_nm))
        self._last_velocity = (r.hs_length - L_before) / float(dt_s)
        self._last = None
        return r

    def step_force_N(self, dt_s: float, f_act: float, force_cmd_N: float
                     ) -> ForceControlStepResult:
        """:meth:`step` with the command in N (needs ``cross_section_area_m2``)."""
        if self.cross_section_area_m2 is None:
            raise ParameterError("step_force_N needs cross_section_area_m2")
        return self.step(dt_s, f_act, float(force_cmd_N) / self.cross_section_area_m2)

    def step(self, dt_s: float, f_act: float, force_cmd_N_per_m2: float
             ) -> ForceControlStepResult:
        """Advance by dt_s (s) at activation f_act (0..1) so the force meets the command.

        Args:
            dt_s: time step, s.
            f_act: activation, fraction 0..1.
            force_cmd_N_per_m2: commanded total force as stress, N m^-2 (>= 0;
                0 is a release to zero load).

        Returns:
            A :class:`ForceControlStepResult`. Invalid input raises
            :class:`ModelInputError` and leaves the state untouched.
        """
        dt = check.time_step_s(dt_s)
        fa = check.fraction(f_act, "f_act")
        Fc = check.finite(force_cmd_N_per_m2, "force_cmd_N_per_m2")
        model = self.model
        saved = model.get_state()
        L = float(saved["hs_length_nm"][0])
        fb = model.last.f_bound
        slope = self._k_bridge * fb + passive_slope_N_per_m2_per_nm(self._p, L)
        F_now = model.last.force
        # Newton guess from the present force, with the last velocity as a predictor
        x0 = L + self._last_velocity * dt
        if slope > 0:
            x0 = L + (Fc - F_now) / slope
        lo = max(self.min_length_nm, self._p.min_length_nm)
        hi = min(self.max_length_nm, L + self._max_stretch_nm)
        if hi < lo:
            hi = lo
        tol = self.atol_N_per_m2 + self.rtol * abs(Fc)
        holder: list[Any] = [None]
        first = [True]

        def trial(c: float) -> float:
            if not first[0]:
                model.set_state(saved)
            first[0] = False
            r = model.step(dt, fa, float(c))
            holder[0] = r
            return r.force - Fc

        res = solve_increasing(trial, x0, slope, lo, hi, tol)
        r = holder[0]
        velocity = (r.hs_length - L) / dt
        self._last_velocity = velocity
        area = self.cross_section_area_m2
        out = ForceControlStepResult(
            time_s=r.time_s, force_N_per_m2=r.force, force_active_N_per_m2=r.force_active,
            force_passive_N_per_m2=r.force_passive, force_cmd_N_per_m2=Fc,
            residual_N_per_m2=r.force - Fc,
            force_N=r.force * area if area is not None else math.nan,
            hs_length_nm=r.hs_length, cmd_length_nm=r.cmd_length,
            velocity_nm_per_s=velocity, shortening_velocity_nm_per_s=-velocity,
            f_bound=r.f_bound, f_overlap=r.f_overlap, f_act=r.f_act, slack=r.slack,
            at_length_limit=res.at_limit, converged=res.converged, n_trials=res.n_trials)
        self._last = out
        return out


# ------------------------------------------------------------- experiments
def _isometric_force(params: HalfSarcomereParams, length_nm: float, f_act: float,
                     settle_s: float, dt_s: float, backend: str = "auto") -> tuple[float, Any]:
    hs = HalfSarcomere(params, length_nm, backend=backend)
    r = None
    for _ in range(int(round(settle_s / dt_s))):
        r = hs.step(dt_s, f_act, float(length_nm))
    return r.force, hs.get_state()


def run_isotonic_release(params: HalfSarcomereParams | str = "thesis",
                         load_fractions: Sequence[float] = (0.0, 0.1, 0.2, 0.4, 0.6, 0.8),
                         f_act: float = 1.0, length_nm: float | None = None,
                         settle_s: float = 1.0, release_s: float = 0.1,
                         window_s: tuple[float, float] = (0.01, 0.04), dt_s: float = 1e-3,
                         backend: str = "auto") -> dict[str, Any]:
    """Isotonic releases: force-velocity by the lab method.

    The half-sarcomere is held isometric at ``length_nm`` (default L0) at
    activation ``f_act`` for ``settle_s``; the force is then stepped to
    ``load_fraction`` * isometric force and held there (force control) for
    ``release_s``. The shortening velocity is the slope of a straight-line fit
    of length against time over ``window_s`` after the release (after the quick
    elastic recoil of the bridges).

    Returns:
        dict with ``load_fraction``, ``force_N_per_m2`` (the loads),
        ``velocity_nm_per_s`` (shortening positive), ``force_iso_N_per_m2``, ``t_s``
        (time after release, s) and ``hs_length_nm`` (T x loads) traces,
        ``force_trace_N_per_m2``, ``quick_recoil_nm`` (length change in the first step)
        and ``slack`` (any slack step inside the window).
    """
    p = preset(params) if isinstance(params, str) else params
    L0 = p.optimal_length_nm if length_nm is None else float(length_nm)
    F_iso, state = _isometric_force(p, L0, f_act, settle_s, dt_s, backend)
    n = int(round(release_s / dt_s))
    t = (np.arange(n) + 1) * dt_s
    loads = np.asarray(load_fractions, dtype=float)
    lengths = np.empty((n, loads.size))
    forces = np.empty((n, loads.size))
    slack = np.zeros(loads.size, dtype=bool)
    fc = ForceControlledHalfSarcomere(p, L0, backend=backend)
    w = (t >= window_s[0] - 1e-12) & (t <= window_s[1] + 1e-12)
    for j, frac in enumerate(loads):
        fc.set_state({"model": state, "last_velocity": 0.0, "last": None})
        for k in range(n):
            r = fc.step(dt_s, f_act, frac * F_iso)
            lengths[k, j] = r.hs_length_nm
            forces[k, j] = r.force_N_per_m2
            if w[k] and r.slack:
                slack[j] = True
    vel = np.array([-np.polyfit(t[w], lengths[w, j], 1)[0] for j in range(loads.size)])
    return {"load_fraction": loads, "force_N_per_m2": loads * F_iso,
            "velocity_nm_per_s": vel, "force_iso_N_per_m2": F_iso, "t_s": t,
            "hs_length_nm": lengths, "force_trace_N_per_m2": forces,
            "quick_recoil_nm": L0 - lengths[0], "slack": slack, "length_nm": L0,
            "window_s": tuple(window_s)}


def run_ramp_force_velocity(params: HalfSarcomereParams | str = "thesis",
                            velocities_nm_per_s: Sequence[float] = (0, 25, 50, 100, 150, 200),
                            f_act: float = 1.0, length_nm: float | None = None,
                            settle_s: float = 1.0, read_s: float = 0.025, dt_s: float = 1e-3,
                            backend: str = "auto") -> dict[str, Any]:
    """Force-velocity by the ramp method (length control), for comparison.

    From an isometric hold at the start length, the half-sarcomere shortens at a
    constant velocity (shortening positive, nm s^-1) and the total force is read
    ``read_s`` into the ramp, when the command passes ``length_nm`` (default L0):
    the ramp starts at length_nm + v read_s.

    Returns:
        dict with ``velocity_nm_per_s``, ``force_N_per_m2`` (at the read point),
        ``force_iso_N_per_m2`` (isometric at length_nm) and ``slack``.
    """
    p = preset(params) if isinstance(params, str) else params
    L0 = p.optimal_length_nm if length_nm is None else float(length_nm)
    F_iso, _ = _isometric_force(p, L0, f_act, settle_s, dt_s, backend)
    v = np.asarray(velocities_nm_per_s, dtype=float)
    n = int(round(read_s / dt_s))
    F = np.empty(v.size)
    slack = np.zeros(v.size, dtype=bool)
    for j, vj in enumerate(v):
        start = L0 + vj * n * dt_s
        hs = HalfSarcomere(p, start, backend=backend)
        for _ in range(int(round(settle_s / dt_s))):
            hs.step(dt_s, f_act, float(start))
        for k in range(n):
            r = hs.step(dt_s, f_act, float(start - vj * (k + 1) * dt_s))
            slack[j] |= r.slack
        F[j] = r.force
    return {"velocity_nm_per_s": v, "force_N_per_m2": F, "force_iso_N_per_m2": F_iso,
            "slack": slack, "length_nm": L0, "read_s": read_s}
