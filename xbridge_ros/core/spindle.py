"""A muscle spindle built from two cross-bridge half-sarcomeres (ROS-free).

The spindle has two intrafusal fibers, each one half-sarcomere of the model of
:mod:`xbridge_ros.core.model` with its own parameter set:

* the dynamic **bag** fiber (bag1 of Mileusnic et al. 2006), driven by gamma
  dynamic fusimotor drive, with slower cross-bridge cycling;
* the static **chain** fiber (standing for bag2 + chain), driven by gamma
  static drive, with the muscle's (thesis) cycling rates.

Both fibers receive the same stretch as the muscle (they lie in parallel with
the extrafusal fibers). The afferent model follows Blum et al. 2017 (Ia firing
is a thresholded linear combination of force and its rate of change, *yank*)
and Blum et al. 2020 (the dynamic fiber's force and yank drive one component,
the static fiber's force another; the Ia ending takes the larger and part of the
smaller: partial occlusion). Per step, with F in N m^-2, yank Y in N m^-2 s^-1:

    f_act,bag   = a0_bag   + (1 - a0_bag)   * gamma_dynamic
    f_act,chain = a0_chain + (1 - a0_chain) * gamma_static
    L_intrafusal = L_ref + length_gain * (L_muscle - L_ref)
    Y_raw   = (F_bag(t) - F_bag(t - dt)) / dt
    Y_f    <- Y_f + dt / (tau_Y + dt) * (Y_raw - Y_f)           (backward-Euler low-pass)
    Y       = max(0, Y_f)                                       (reported bag_yank)
    D       = k_dyn  * max(0, F_bag - F_thr,bag) + k_Y * max(0, Y - Y_thr)
    S       = k_stat * max(0, F_chain - F_thr,chain)
    Ia      = clip(max(D, S) + c_occ * min(D, S) - Ia_thr, 0, r_max)
    II      = clip(k_II,chain * max(0, F_chain - F_thr,chain)
                   + k_II,bag * max(0, F_bag - F_thr,bag) - II_thr, 0, r_max)

Units are in every field name of :class:`SpindleParams`; see ``docs/spindle.md``
for the sources of the defaults and the limits of the model.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

import numpy as np

from . import validation as check
from .model import HalfSarcomereBatch, ModelInputError
from .numerics import no_root_message
from .params import HalfSarcomereParams, ParameterError, preset
from .spindle_afferents import AFFERENT_FIELDS, afferent_rates

#: Default factor applied to every attachment and detachment rate of the bag fiber.
BAG_RATE_SCALE = 0.5


def slowed_cycling(params: HalfSarcomereParams, factor: float) -> HalfSarcomereParams:
    """``params`` with every attachment and detachment rate multiplied by ``factor``.

    Scaling attachment f(x) and detachment g(x) by the same factor keeps the
    isometric steady state (f / (f + g) per bin, hence force at a given
    activation) and stretches every time constant of cross-bridge cycling by
    1 / factor, so the short-range stiffness lasts longer and recovers more slowly.
    Both rate sets (``thesis`` and ``gaussian_quartic``) are scaled.
    """
    if not (math.isfinite(factor) and factor > 0):
        raise ParameterError(f"rate factor={factor!r} must be a finite number > 0")
    return params.replace(
        attach_rate_per_s=params.attach_rate_per_s * factor,
        detach_base_per_s=params.detach_base_per_s * factor,
        detach_offset_per_s=params.detach_offset_per_s * factor,
        detach_neg_coeff_per_s_nm3=params.detach_neg_coeff_per_s_nm3 * factor,
        detach_pos_coeff_per_s_nm3=params.detach_pos_coeff_per_s_nm3 * factor,
        k1_per_s=params.k1_per_s * factor,
        k2_per_s=params.k2_per_s * factor,
        k3_per_s_nm4=params.k3_per_s_nm4 * factor,
    )


def default_bag_params() -> HalfSarcomereParams:
    """The dynamic bag fiber: thesis_passive preset, all cycling rates x BAG_RATE_SCALE."""
    return slowed_cycling(preset("thesis_passive"), BAG_RATE_SCALE).replace(
        description=f"spindle dynamic bag fiber: thesis_passive with attachment and "
                    f"detachment rates x {BAG_RATE_SCALE} (slower cycling)")


def default_chain_params() -> HalfSarcomereParams:
    """The static chain fiber: the thesis_passive preset unchanged."""
    return preset("thesis_passive").replace(
        description="spindle static chain fiber: thesis_passive (thesis rates, linear "
                    "passive force)")


@dataclass(frozen=True)
class SpindleParams:
    """Parameters of the two-fiber spindle and its afferent endings (units in names).

    Intrafusal fibers
        ``bag_params``: dynamic bag fiber. Default: ``thesis_passive`` with every
        attachment and detachment rate x 0.5 (:func:`default_bag_params`). Blum et
        al. 2020 give the dynamic fiber slower myosin cycling than the static
        fiber, which is what makes its short-range stiffness (and so the Ia
        initial burst) history-dependent on the time scale of seconds; the factor
        0.5 is our choice, not a fitted value (Blum et al. fit their own rate
        functions, not a factor on the thesis's): with it the bag fiber stays
        slack for ~4.0 s after the history protocol's second release, so the
        burst recovers within the thesis's 0..10 s rests (90 % after 4 s).
        ``chain_params``: static chain fiber. Default: ``thesis_passive`` (thesis
        rates). Both carry the published linear passive force (MODEL_SPEC:
        100 N m^-2 nm^-1 above 1050 nm) so that the static ending sees length
        even where the active force-length curve is flat; the rates and the
        passive element are the ones the muscle model already documents.
        ``baseline_activation_bag`` / ``baseline_activation_chain`` (fraction):
        activation of each fiber with no fusimotor drive. Default 0.3 (our
        choice). Blum et al. 2017 and 2020 attribute the initial burst in
        *passive* muscle to resting cross-bridges in intrafusal fibers; a fiber
        with f_act = 0 has none and shows no history dependence at all (its
        force is passive only). Activation = baseline + (1 - baseline) * gamma,
        gamma in [0, 1]. 0.3 gives a resting force of 5.67e4 N m^-2 per fiber
        at 1130 nm (8.0e3 of it passive) and resting rates in the usual range
        (Ia 14.3, II 8.3 spikes/s at 1130 nm; Ia 17.8 at L0). Gamma drive is
        a fraction of the activation left above the baseline; its scale (what
        fusimotor firing rate gamma = 1 stands for) is not calibrated.
    Length mapping
        ``length_reference_nm``, ``length_gain`` (dimensionless): the intrafusal
        half-sarcomere length is L_ref + gain (L_muscle - L_ref). Default gain 1
        (the same stretch as the muscle: spindles lie in parallel with the
        extrafusal fibers, Mileusnic et al. 2006) and L_ref 1160 nm (L0). Pass
        the muscle's *commanded* half-sarcomere length (the imposed stretch); each
        intrafusal fiber then goes slack on its own.
    Yank
        ``yank_filter_time_constant_s``: first-order low-pass of the bag force
        derivative. Default 0.005 s (our choice: a few 1 ms steps, so a single
        step of force does not make a one-step spike of yank; short against the
        initial burst's ~20-50 ms). 0 disables the filter.
        ``yank_threshold_N_per_m2_per_s``: yank below this does not drive the
        ending. Default 0 (our choice). Only the positive part of yank enters
        (the issue's "positive yank"): shortening silences the yank term rather
        than inhibiting the ending.
    Dynamic (bag) component (Blum et al. 2017: IFR ~ k_F F + k_Y dF/dt, thresholded)
        ``k_dynamic_bag_spikes_per_s_per_N_per_m2`` (default 1e-3),
        ``dynamic_threshold_bag_N_per_m2`` (4e4), ``k_yank_bag_spikes_per_s_per_N_per_m2_per_s``
        (1.5e-4, i.e. k_Y / k_F = 0.15 s). The form is Blum et al.'s; their gains
        were fitted to whole-muscle force in N and do not carry over to stress in
        one half-sarcomere, so the numbers are our calibration to the usual
        ranges of cat Ia firing: the threshold sits below the resting force
        (5.67e4 N m^-2 at 1130 nm with the default baseline) so the ending fires
        at rest; 73 spikes/s late in a 118.2 nm/s, 70.9 nm stretch; an initial
        burst of 194 spikes/s at its onset (docs/spindle.md has the measured
        numbers). k_Y / k_F = 0.15 s is also ours: it sets the burst's size
        against the ramp's dynamic response.
    Static (chain) component
        ``k_static_chain_spikes_per_s_per_N_per_m2`` (1e-3),
        ``static_threshold_chain_N_per_m2`` (4e4): our calibration, as above.
    Combination
        ``ia_occlusion_factor``: Ia = max(D, S) + c * min(D, S). Default 0.156, the
        partial-occlusion coefficient of the primary ending in Mileusnic et al.
        2006; Blum et al. 2020 combine their dynamic and static components by a
        max-plus-fraction rule of this kind (to our reading of the paper; we
        take the value from Mileusnic et al., not from Blum et al.).
        ``ia_threshold_spikes_per_s``: subtracted from the combined drive before
        rectification (a recruitment threshold). Default 5 (our choice).
        ``ii_k_chain_spikes_per_s_per_N_per_m2``, ``ii_k_bag_spikes_per_s_per_N_per_m2``,
        ``ii_threshold_spikes_per_s``: the group II ending lies on the static
        fibers (Mileusnic et al. 2006: bag2 and chain, not bag1), so it takes
        chain force and, by default, nothing from the dynamic bag fiber (0).
        Gain 0.8e-3 and threshold 5 spikes/s: our calibration (II below Ia,
        ~8 spikes/s at rest, no yank term, so no initial burst).
        ``max_rate_spikes_per_s``: saturation of both outputs. Default 500 (our
        choice; a bound well above physiological Ia rates).
    """

    bag_params: HalfSarcomereParams = field(default_factory=default_bag_params)
    chain_params: HalfSarcomereParams = field(default_factory=default_chain_params)
    baseline_activation_bag: float = 0.3
    baseline_activation_chain: float = 0.3
    length_reference_nm: float = 1160.0
    length_gain: float = 1.0
    yank_filter_time_constant_s: float = 0.005
    yank_threshold_N_per_m2_per_s: float = 0.0
    k_dynamic_bag_spikes_per_s_per_N_per_m2: float = 1.0e-3
    dynamic_threshold_bag_N_per_m2: float = 4.0e4
    k_yank_bag_spikes_per_s_per_N_per_m2_per_s: float = 1.5e-4
    k_static_chain_spikes_per_s_per_N_per_m2: float = 1.0e-3
    static_threshold_chain_N_per_m2: float = 4.0e4
    ia_occlusion_factor: float = 0.156
    ia_threshold_spikes_per_s: float = 5.0
    ii_k_chain_spikes_per_s_per_N_per_m2: float = 0.8e-3
    ii_k_bag_spikes_per_s_per_N_per_m2: float = 0.0
    ii_threshold_spikes_per_s: float = 5.0
    max_rate_spikes_per_s: float = 500.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise :class:`ParameterError` naming the first invalid value."""
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("bag_params", "chain_params"):
                if not isinstance(value, HalfSarcomereParams):
                    raise ParameterError(f"spindle parameter {f.name}={value!r} is not a "
                                         f"HalfSarcomereParams")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ParameterError(f"spindle parameter {f.name}={value!r} is not a "
                                     f"finite number")
            if f.name != "length_reference_nm" and value < 0:
                raise ParameterError(f"spindle parameter {f.name}={value!r} must be >= 0")
        for name in ("baseline_activation_bag", "baseline_activation_chain",
                     "ia_occlusion_factor"):
            if getattr(self, name) > 1:
                raise ParameterError(f"spindle parameter {name}={getattr(self, name)!r} "
                                     f"must be <= 1")
        if self.length_gain <= 0:
            raise ParameterError(f"spindle parameter length_gain={self.length_gain!r} "
                                 f"must be > 0")
        b, c = self.bag_params, self.chain_params
        if (b.x_min_nm, b.dx_nm, b.n_bins) != (c.x_min_nm, c.dx_nm, c.n_bins):
            raise ParameterError("spindle bag_params and chain_params must use the same "
                                 "strain grid (x_min_nm, x_max_nm, dx_nm)")

    def replace(self, **changes: Any) -> SpindleParams:
        """A copy with some fields changed (validated)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ParameterError(f"unknown spindle parameter(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """All fields as a plain dict; the fiber parameter sets as nested dicts."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if isinstance(v, HalfSarcomereParams) else v
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SpindleParams:
        """Inverse of :meth:`to_dict`; fiber sets may be dicts (or carry a ``preset`` key)."""
        data = dict(data)
        for key in ("bag_params", "chain_params"):
            if key in data and not isinstance(data[key], HalfSarcomereParams):
                data[key] = HalfSarcomereParams.from_dict(data[key])
        unknown = set(data) - {f.name for f in fields(cls)}
        if unknown:
            raise ParameterError(f"unknown spindle parameter(s): {', '.join(sorted(unknown))}")
        return cls(**data)


@dataclass(frozen=True)
class SpindleOutput:
    """Outputs of one step of one spindle.

    Attributes:
        time_s: model time after the step, s.
        ia_rate_spikes_per_s: primary (Ia) afferent firing rate, spikes/s, >= 0.
        ii_rate_spikes_per_s: secondary (II) afferent firing rate, spikes/s, >= 0.
        bag_force: total force of the dynamic bag fiber, N m^-2.
        chain_force: total force of the static chain fiber, N m^-2.
        bag_yank: positive part of the filtered rate of change of bag force, N m^-2 s^-1.
        dynamic_drive: the bag (dynamic) component D, spikes/s.
        static_drive: the chain (static) component S, spikes/s.
        bag_length: bag fiber half-sarcomere length, nm.
        chain_length: chain fiber half-sarcomere length, nm.
        bag_slack: bag fiber slack this step.
        chain_slack: chain fiber slack this step.
    """

    time_s: float
    ia_rate_spikes_per_s: float
    ii_rate_spikes_per_s: float
    bag_force: float
    chain_force: float
    bag_yank: float
    dynamic_drive: float
    static_drive: float
    bag_length: float
    chain_length: float
    bag_slack: bool
    chain_slack: bool


@dataclass(frozen=True)
class SpindleBatchOutput:
    """Outputs of one step of N spindles: arrays of shape (N,), fields as SpindleOutput."""

    time_s: float
    ia_rate_spikes_per_s: np.ndarray
    ii_rate_spikes_per_s: np.ndarray
    bag_force: np.ndarray
    chain_force: np.ndarray
    bag_yank: np.ndarray
    dynamic_drive: np.ndarray
    static_drive: np.ndarray
    bag_length: np.ndarray
    chain_length: np.ndarray
    bag_slack: np.ndarray
    chain_slack: np.ndarray

    def spindle(self, i: int) -> SpindleOutput:
        """The outputs of spindle i."""
        out: dict[str, Any] = {"time_s": self.time_s}
        d = self.__dict__
        for k in _ARRAY_FIELDS:
            out[k] = d[k].item(i)  # a Python float, or bool for the slack arrays
        # the frozen dataclass's fields, set at once (its __init__ costs as much again)
        res = _new_object(SpindleOutput)
        _set_attr(res, "__dict__", out)
        return res


_ARRAY_FIELDS = tuple(f.name for f in fields(SpindleBatchOutput) if f.name != "time_s")
_new_object = object.__new__
_set_attr = object.__setattr__


class _Rows(NamedTuple):
    """The fields of a fiber step result that SpindleBatch._outputs reads."""

    time_s: float
    force: np.ndarray
    hs_length: np.ndarray
    slack: np.ndarray


class SpindleBatch:
    """N independent spindles, advanced together (their 2N fibers are one model batch).

    Args:
        params: one :class:`SpindleParams` for all spindles or one per spindle
            (default: ``SpindleParams()``).
        n_spindles: number of spindles when ``params`` is a single set (default 1).
        initial_length_nm: the *muscle* half-sarcomere length at rest, nm (scalar
            or one per spindle); default the length reference (L0, 1160 nm).

    Cells of the underlying :class:`HalfSarcomereBatch`: bag fibers 0..N-1, then
    chain fibers N..2N-1.
    """

    def __init__(self, params: SpindleParams | Sequence[SpindleParams] | None = None,
                 n_spindles: int | None = None,
                 initial_length_nm: float | Sequence[float] | None = None) -> None:
        if params is None:
            params = SpindleParams()
        if isinstance(params, SpindleParams):
            n = 1 if n_spindles is None else int(n_spindles)
            if n < 1:
                raise ParameterError(f"n_spindles={n_spindles!r} must be >= 1")
            plist = [params] * n
        else:
            plist = list(params)
            if not plist:
                raise ParameterError("params: need at least one SpindleParams")
            if n_spindles is not None and n_spindles != len(plist):
                raise ParameterError(f"n_spindles={n_spindles!r} does not match "
                                     f"{len(plist)} parameter sets")
        for p in plist:
            if not isinstance(p, SpindleParams):
                raise ParameterError(f"params: {p!r} is not a SpindleParams")
        self._params = tuple(plist)
        self.n_spindles = n = len(plist)
        arr = lambda name: np.array([getattr(p, name) for p in plist], dtype=np.float64)  # noqa: E731
        self._a0 = np.concatenate([arr("baseline_activation_bag"),
                                   arr("baseline_activation_chain")])
        self._Lref = arr("length_reference_nm")
        self._gain = arr("length_gain")
        self._tau = arr("yank_filter_time_constant_s")
        self._afferent_k = np.array([arr(f) for f in AFFERENT_FIELDS])
        fiber_params = [p.bag_params for p in plist] + [p.chain_params for p in plist]
        L_muscle = self._muscle_lengths(
            self._Lref if initial_length_nm is None else initial_length_nm,
            "initial_length_nm")
        self._initial_muscle_length = L_muscle
        self._fibers = HalfSarcomereBatch(fiber_params, 2 * n,
                                          np.tile(self._intrafusal(L_muscle), 2))
        self._fa_cache: tuple[tuple[Any, Any], np.ndarray] | None = None
        self._gain_cache: tuple[float, np.ndarray] | None = None
        # afferent_rates, compiled where the fibers are (the same floats, a third of the cost)
        self._rates = self._fibers._impl._kern.afferent_rates \
            if self._fibers.backend == "numba" else afferent_rates
        self.reset()

    # ---------------------------------------------------------------- set-up
    @property
    def params(self) -> tuple[SpindleParams, ...]:
        """The parameter set of each spindle."""
        return self._params

    @property
    def fibers(self) -> HalfSarcomereBatch:
        """The underlying batch of 2N intrafusal half-sarcomeres (bag 0..N-1, chain N..2N-1).

        Read-only use (its ``last``, ``bound_distribution``); stepping it directly
        bypasses the yank filter.
        """
        return self._fibers

    @property
    def time_s(self) -> float:
        """Model time, s."""
        return self._fibers.time_s

    @property
    def last(self) -> SpindleBatchOutput:
        """The outputs of the last step (or of the rest state after reset)."""
        return self._last

    def _muscle_lengths(self, value: Any, name: str) -> np.ndarray:
        v = check.vector(value, name, self.n_spindles, what="spindles")
        if not np.all(np.isfinite(v)):
            raise ModelInputError(f"{name}={value!r} must be finite")
        return v

    def _intrafusal(self, L_muscle: np.ndarray) -> np.ndarray:
        L = self._Lref + self._gain * (L_muscle - self._Lref)  # (N,) or (T, N)
        bad = ~(L > 0)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise ModelInputError(f"muscle length {L_muscle.flat[i]!r} nm maps to intrafusal "
                                  f"length {L.flat[i]!r} nm (spindle {i % self.n_spindles}): "
                                  f"must be > 0")
        return L

    def reset(self, length_nm: float | Sequence[float] | None = None) -> None:
        """Back to the initial state: no heads bound, no drive, yank 0, time 0, at the
        initial or given muscle length (nm). Call :meth:`settle` for a rested spindle."""
        if length_nm is not None:
            self._initial_muscle_length = self._muscle_lengths(length_nm, "length_nm")
        L = np.tile(self._intrafusal(self._initial_muscle_length), 2)
        self._fibers.reset(L)
        n = self.n_spindles
        self._F_prev = self._fibers.last.force[:n].copy()
        self._yank_f = np.zeros(n)
        self._last = self._outputs(self._fibers.last, np.zeros(n))

    # ------------------------------------------------------------------- step
    def _gamma(self, value: Any, name: str) -> np.ndarray:
        v = self._muscle_lengths(value, name)
        check.check_fractions(v, name, what="spindle")
        return v

    def step(self, dt_s: float, length_nm: float | Sequence[float],
             gamma_dynamic: float | Sequence[float] = 0.0,
             gamma_static: float | Sequence[float] = 0.0) -> SpindleBatchOutput:
        """Advance by dt_s (s) with the muscle half-sarcomere length (nm) and the
        fusimotor drives (fractions 0..1: 0 = none, 1 = maximal).

        Scalars apply to every spindle; arrays have shape (N,). Invalid input
        raises :class:`ModelInputError` and leaves the state untouched.
        """
        f_act = self._fusimotor_activation(gamma_dynamic, gamma_static)
        L = np.tile(self._intrafusal(self._muscle_lengths(length_nm, "length_nm")), 2)
        res = self._fibers.step(dt_s, f_act, L)   # validates dt_s before changing state
        dt = float(dt_s)
        n = self.n_spindles
        F_bag = res.force[:n]
        y_raw = (F_bag - self._F_prev) / dt
        a = self._yank_gain(dt)
        self._yank_f = self._yank_f + a * (y_raw - self._yank_f)
        self._F_prev = F_bag.copy()
        self._last = self._outputs(res, self._yank_f)
        return self._last

    def run_held(self, dt_s: float, length_nm: Any,
                 gamma_dynamic: float | Sequence[float] = 0.0,
                 gamma_static: float | Sequence[float] = 0.0) -> SpindleBatchOutput:
        """T steps of dt_s (s) with the muscle lengths of each step and the fusimotor
        drives held; returns the last step's outputs.

        The same as T calls of :meth:`step` (``length_nm[k]`` in call k, the same
        drives in every call): outputs and final state are bit-identical. With numba,
        one kernel call (:func:`kernels.run_spindle_cells`); with numpy, the fibers run
        as one :meth:`HalfSarcomereBatch.run`; the yank filter goes step by step with
        the float operations of :meth:`step` in both. ``length_nm`` has shape (T,) (the same
        for every spindle) or (T, N), T >= 1. Every input is checked before the first
        step: invalid input raises :class:`ModelInputError` and leaves the state
        untouched.
        """
        f_act = self._fusimotor_activation(gamma_dynamic, gamma_static)
        n = self.n_spindles
        if n == 1 and type(length_nm) is np.ndarray and length_nm.ndim == 1 \
                and length_nm.dtype == np.float64:
            Lm = length_nm.reshape(-1, 1)  # a view: read only (its values are checked below)
        else:
            Lm = check.series(length_nm, "length_nm", n)
        T = Lm.shape[0]
        if T == 0:
            raise ModelInputError("length_nm: run_held needs at least one step")
        dt = check.time_step_s(dt_s)
        fibers = self._fibers
        if fibers.backend == "numba":  # one kernel call; it checks the lengths
            impl = fibers._impl
            out = np.empty((T, 2 * n, impl._kern.N_OUT))
            aff = np.empty((5, n))
            st = impl._kern.run_spindle_cells(
                impl.S, impl.constants(dt), f_act, Lm, self._Lref, self._gain,
                self._yank_gain(dt), dt, self._F_prev, self._yank_f, self._afferent_k, out,
                aff)
            if st == -1:
                rows = out[T - 1]
                fibers._book_held(dt, T, rows)
                # views of this call's own arrays: no copies needed
                self._last = self._outputs(_Rows(fibers.time_s, rows[:, 0], rows[:, 5],
                                                 rows[:, 6] != 0), self._yank_f, aff, False)
                return self._last
            if st >= 0:
                raise ModelInputError(no_root_message(st))
            # -2: a length the validating path below refuses, saying which
        if not np.all(np.isfinite(Lm)):
            raise ModelInputError(f"length_nm={length_nm!r} must be finite")
        L = self._intrafusal(Lm)
        res = fibers.run(dt, np.broadcast_to(f_act, (T, 2 * n)),
                         np.concatenate([L, L], axis=1))  # validates first
        F_bag = res["force"][:, :n]
        a = self._yank_gain(dt).tolist()
        yank, F_prev = self._yank_f.tolist(), self._F_prev.tolist()
        # the filter of step() one step at a time, with Python floats (the same IEEE
        # double operations as numpy's on (N,) arrays, without their per-call cost)
        for i, forces in enumerate(F_bag.T.tolist()):
            y, Fp, ai = yank[i], F_prev[i], a[i]
            for F in forces:
                y = y + ai * ((F - Fp) / dt - y)
                Fp = F
            yank[i] = y
        self._yank_f = np.array(yank)
        self._F_prev = F_bag[-1].copy()
        self._last = self._outputs(fibers.last, self._yank_f)
        return self._last

    def _yank_gain(self, dt: float) -> np.ndarray:
        """dt / (tau + dt), the yank filter's gain per spindle (of the last dt, kept)."""
        cached = self._gain_cache
        if cached is None or cached[0] != dt:
            cached = self._gain_cache = (dt, dt / (self._tau + dt))
        return cached[1]

    def _fusimotor_activation(self, gamma_dynamic: Any, gamma_static: Any) -> np.ndarray:
        """The fibers' activations (2N,) of validated fusimotor drives (the last pair of
        scalars is remembered: a new array only when they change)."""
        key = (gamma_dynamic, gamma_static)
        cached = self._fa_cache
        if cached is not None and type(gamma_dynamic) is float \
                and type(gamma_static) is float and cached[0] == key:
            return cached[1]
        gd = self._gamma(gamma_dynamic, "gamma_dynamic")
        gs = self._gamma(gamma_static, "gamma_static")
        f_act = np.clip(self._a0 + (1.0 - self._a0) * np.concatenate([gd, gs]), 0.0, 1.0)
        if type(gamma_dynamic) is float and type(gamma_static) is float:
            self._fa_cache = (key, f_act)
        return f_act

    def _outputs(self, res: Any, yank_f: np.ndarray, aff: Any = None, copy: bool = True
                 ) -> SpindleBatchOutput:
        """The outputs of the fibers' step result res (time_s, force, hs_length, slack of
        the 2N fibers) and the filtered yank; aff: their :func:`afferent_rates` if known;
        copy=False: res's arrays are the caller's own, used as they are."""
        n = self.n_spindles
        F_bag, F_chain = res.force[:n], res.force[n:]
        if aff is None:
            aff = self._rates(F_bag, F_chain, yank_f, self._afferent_k)
        yank, D, S, ia, ii = aff
        L, slack = res.hs_length, res.slack
        if copy:
            F_bag, F_chain, L, slack = F_bag.copy(), F_chain.copy(), L.copy(), slack.copy()
        out = _new_object(SpindleBatchOutput)  # the frozen dataclass without its __init__
        _set_attr(out, "__dict__", dict(
            time_s=res.time_s, ia_rate_spikes_per_s=ia, ii_rate_spikes_per_s=ii,
            bag_force=F_bag, chain_force=F_chain, bag_yank=yank, dynamic_drive=D,
            static_drive=S, bag_length=L[:n], chain_length=L[n:], bag_slack=slack[:n],
            chain_slack=slack[n:]))
        return out

    def settle(self, duration_s: float = 3.0, dt_s: float = 1e-3,
               length_nm: float | Sequence[float] | None = None,
               gamma_dynamic: float | Sequence[float] = 0.0,
               gamma_static: float | Sequence[float] = 0.0) -> SpindleBatchOutput:
        """Hold isometrically for duration_s (default 3 s) so the resting cross-bridges
        form and the yank filter decays; returns the last output.

        ``length_nm`` defaults to the initial muscle length. Call after construction
        or :meth:`reset` to start from a rested spindle instead of from no bound heads:
        without it the first steps show a start-up transient of Ia (the fiber force
        develops within ~50 ms, a positive yank; ~400 spikes/s at the defaults).

        Args:
            duration_s: hold duration, s.
            dt_s: time step, s.
            length_nm: muscle half-sarcomere length held, nm (default: initial).
            gamma_dynamic: gamma dynamic drive during the hold, fraction 0..1.
            gamma_static: gamma static drive during the hold, fraction 0..1.
        """
        L = self._initial_muscle_length if length_nm is None else length_nm
        steps = int(round(float(duration_s) / float(dt_s)))
        if steps <= 0:
            return self._last
        L = np.broadcast_to(self._muscle_lengths(L, "length_nm"), (steps, self.n_spindles))
        return self.run_held(dt_s, L, gamma_dynamic, gamma_static)

    # ----------------------------------------------------------------- state
    def get_state(self) -> dict[str, Any]:
        """Everything :meth:`set_state` needs to continue bit-identically (copies)."""
        return {"fibers": self._fibers.get_state(), "bag_force_prev": self._F_prev.copy(),
                "yank_filtered": self._yank_f.copy(),
                "initial_muscle_length_nm": self._initial_muscle_length.copy()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state` (of a batch of the same size)."""
        n = self.n_spindles
        vecs = {}
        for key in ("bag_force_prev", "yank_filtered", "initial_muscle_length_nm"):
            v = np.array(state[key], dtype=np.float64).reshape(-1)
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise ModelInputError(f"state {key} must be {n} finite values")
            vecs[key] = v.copy()
        self._fibers.set_state(state["fibers"])
        self._F_prev = vecs["bag_force_prev"]
        self._yank_f = vecs["yank_filtered"]
        self._initial_muscle_length = vecs["initial_muscle_length_nm"]
        self._last = self._outputs(self._fibers.last, self._yank_f)


class Spindle:
    """One spindle with scalar inputs and outputs (a :class:`SpindleBatch` of one).

    Example (a muscle node, once per model step)::

        spindle = Spindle(SpindleParams(), initial_length_nm=1130.0)
        spindle.settle()                       # 3 s isometric: resting cross-bridges
        out = spindle.step(1e-3, muscle_cmd_length_nm, gamma_dynamic, gamma_static)
        out.ia_rate_spikes_per_s, out.ii_rate_spikes_per_s
    """

    def __init__(self, params: SpindleParams | None = None,
                 initial_length_nm: float | None = None) -> None:
        self._batch = SpindleBatch(params, 1, initial_length_nm)

    @property
    def params(self) -> SpindleParams:
        """The parameter set."""
        return self._batch.params[0]

    @property
    def batch(self) -> SpindleBatch:
        """The underlying one-spindle batch."""
        return self._batch

    @property
    def time_s(self) -> float:
        """Model time, s."""
        return self._batch.time_s

    @property
    def last(self) -> SpindleOutput:
        """Outputs of the last step (or of the rest state)."""
        return self._batch.last.spindle(0)

    def step(self, dt_s: float, length_nm: float, gamma_dynamic: float = 0.0,
             gamma_static: float = 0.0) -> SpindleOutput:
        """Advance by dt_s (s): muscle half-sarcomere length (nm), fusimotor drives (0..1)."""
        for name, value in (("length_nm", length_nm), ("gamma_dynamic", gamma_dynamic),
                            ("gamma_static", gamma_static)):
            if type(value) is not float:  # a float is a scalar
                check.scalar(value, name)
        return self._batch.step(dt_s, length_nm, gamma_dynamic, gamma_static).spindle(0)

    def run_held(self, dt_s: float, length_nm: Any, gamma_dynamic: float = 0.0,
                 gamma_static: float = 0.0) -> SpindleOutput:
        """T steps with the muscle lengths (nm, shape (T,)) and drives held; the last
        output (bit-identical to T calls of :meth:`step`; :meth:`SpindleBatch.run_held`)."""
        for name, value in (("gamma_dynamic", gamma_dynamic), ("gamma_static", gamma_static)):
            if type(value) is not float:  # a float is a scalar
                check.scalar(value, name)
        if np.ndim(length_nm) != 1:
            raise ModelInputError(f"length_nm must be a series of shape (T,), not "
                                  f"{np.shape(length_nm)}")
        return self._batch.run_held(dt_s, length_nm, gamma_dynamic, gamma_static).spindle(0)

    def settle(self, duration_s: float = 3.0, dt_s: float = 1e-3,
               length_nm: float | None = None, gamma_dynamic: float = 0.0,
               gamma_static: float = 0.0) -> SpindleOutput:
        """Isometric hold (see :meth:`SpindleBatch.settle`); returns the last output."""
        return self._batch.settle(duration_s, dt_s, length_nm, gamma_dynamic,
                                  gamma_static).spindle(0)

    def reset(self, length_nm: float | None = None) -> None:
        """Back to the initial state (no heads bound, yank 0, time 0) at the initial or
        given muscle length (nm); :meth:`settle` then rests it."""
        self._batch.reset(length_nm)

    def get_state(self) -> dict[str, Any]:
        """A state that :meth:`set_state` restores bit-identically."""
        return self._batch.get_state()

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""
        self._batch.set_state(state)
