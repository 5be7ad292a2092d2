"""The two-state cross-bridge half-sarcomere (MODEL_SPEC.md), single and batched.

Units: lengths nm, time s, force as stress N m^-2, rates s^-1.

:class:`HalfSarcomereBatch` advances N independent half-sarcomeres at once
(different inputs, the same or different parameters on one strain grid);
:class:`HalfSarcomere` is the one-cell form with scalar inputs and outputs.

One step, as MODEL_SPEC orders it (length control):

1. apply the activation and the command; L goes to the command
2. f_overlap from the new L, f_bound = sum(n), A = max(0, min(f_act, f_act f_overlap) - f_bound)
3. exact kinetics over dt with A held: n <- n e^{-g dt} + (f A / g)(1 - e^{-g dt})
4. shift the bound distribution by compliance_factor * dL (linear interpolation)
5. force

Slack: before the step, L_zero, the length at which the present distribution
would bear zero total force, is found by a bracketed root search (see
:meth:`HalfSarcomereBatch._find_zero`). If the command is shorter than L_zero the
step is slack: move to L_zero, run the kinetics without a shift, find L_zero
again, set L = max(L_zero, command) and shift by the difference.
The length never falls below ``min_length_nm``; ``slack`` is reported whenever
the half-sarcomere length differs from the command.

Backends: the step exists twice, as the numpy code of this module (the
reference) and as a numba-compiled kernel (:mod:`xbridge_ros.core.kernels`, the
same algorithm operation for operation, one loop over cells and bins). Both
classes take ``backend="auto"`` (numba when it is installed, else numpy; the
environment variable ``XBRIDGE_ROS_BACKEND`` set to ``numpy`` or ``numba``
overrides what ``auto`` picks), ``"numpy"`` or ``"numba"``. The backends agree
to rounding (about 1e-13 relative); each is bit-for-bit repeatable, and
:meth:`HalfSarcomereBatch.get_state` / :meth:`~HalfSarcomereBatch.set_state`
continue bit-identically within a backend.
"""

from __future__ import annotations

import importlib.util
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .params import HalfSarcomereParams, ParameterError, preset
from .rates import rates_per_s, strain_grid_nm

#: The bracketed root search stops when the bracket is narrower than this (nm).
ROOT_TOLERANCE_NM = 1e-10
_PASSIVE_CODES = {"off": 0, "linear": 1, "exponential": 2}
#: Accepted values of the ``backend`` argument.
BACKENDS = ("auto", "numpy", "numba")
#: Environment variable that chooses the backend ``"auto"`` resolves to.
BACKEND_ENV = "XBRIDGE_ROS_BACKEND"
#: Column names of :meth:`HalfSarcomereBatch.run` (as ``simulate.OUTPUT_COLUMNS``), plus ``t``.
RUN_COLUMNS = ("cmd_length", "hs_length", "f_bound", "force", "force_active",
               "force_passive", "f_overlap", "f_act", "slack")
_kernels_module: Any = None


def numba_available() -> bool:
    """True when numba can be imported (without importing it)."""
    return importlib.util.find_spec("numba") is not None


def _load_kernels() -> Any:
    """The compiled-kernel module (imports numba on first call)."""
    global _kernels_module
    if _kernels_module is None:
        from . import kernels

        if kernels.ROOT_TOLERANCE_NM != ROOT_TOLERANCE_NM:  # pragma: no cover
            raise RuntimeError("kernels.ROOT_TOLERANCE_NM differs from the model's")
        _kernels_module = kernels
    return _kernels_module


def resolve_backend(backend: str = "auto") -> str:
    """The backend (``"numpy"`` or ``"numba"``) that ``backend`` means here and now.

    ``"auto"`` is numba when it imports, else numpy, unless the environment
    variable ``XBRIDGE_ROS_BACKEND`` names one. Asking for ``"numba"`` without
    numba installed raises :class:`ParameterError`.
    """
    if backend not in BACKENDS:
        raise ParameterError(f"backend={backend!r} is not one of {', '.join(BACKENDS)}")
    if backend == "auto":
        env = os.environ.get(BACKEND_ENV, "").strip().lower()
        if env in ("numpy", "numba"):
            backend = env
        elif env not in ("", "auto"):
            raise ParameterError(
                f"{BACKEND_ENV}={env!r} is not one of auto, numpy, numba")
        else:
            if not numba_available():
                return "numpy"
            try:
                _load_kernels()
            except ImportError:
                return "numpy"
            return "numba"
    if backend == "numba":
        if not numba_available():
            raise ParameterError("backend='numba' needs numba (pip install numba)")
        _load_kernels()
    return backend


class ModelInputError(ValueError):
    """A step input (dt, activation, command length) is invalid; the message names it."""


@dataclass(frozen=True)
class StepResult:
    """Outputs of one step of one half-sarcomere.

    Attributes:
        time_s: model time after the step, s.
        force: total force (active + passive), N m^-2.
        force_active: cross-bridge force, N m^-2 (may be negative).
        force_passive: passive force including any constant offset, N m^-2.
        f_bound: fraction of myosin heads bound.
        f_overlap: filament overlap fraction at the final length.
        hs_length: half-sarcomere length after the step, nm.
        cmd_length: commanded length this step applied, nm.
        f_act: activation this step applied (fraction).
        slack: True when hs_length differs from cmd_length (slack, or held at
            the minimum length).
    """

    time_s: float
    force: float
    force_active: float
    force_passive: float
    f_bound: float
    f_overlap: float
    hs_length: float
    cmd_length: float
    f_act: float
    slack: bool


# HalfSarcomere.step builds its StepResult without the frozen-dataclass __init__
# (object.__new__ and the instance dict set at once: a third of the cost)
_new_object = object.__new__
_set_attr = object.__setattr__
#: what HalfSarcomere.step sees when the kernel refused the argument types
_NOT_STEPPED = (-1,)


@dataclass(frozen=True)
class BatchStepResult:
    """Outputs of one step of N half-sarcomeres: arrays of shape (N,), units as StepResult."""

    time_s: float
    force: np.ndarray
    force_active: np.ndarray
    force_passive: np.ndarray
    f_bound: np.ndarray
    f_overlap: np.ndarray
    hs_length: np.ndarray
    cmd_length: np.ndarray
    f_act: np.ndarray
    slack: np.ndarray

    def cell(self, i: int) -> StepResult:
        """The result of cell i as a :class:`StepResult`."""
        return StepResult(
            time_s=self.time_s, force=float(self.force[i]),
            force_active=float(self.force_active[i]),
            force_passive=float(self.force_passive[i]), f_bound=float(self.f_bound[i]),
            f_overlap=float(self.f_overlap[i]), hs_length=float(self.hs_length[i]),
            cmd_length=float(self.cmd_length[i]), f_act=float(self.f_act[i]),
            slack=bool(self.slack[i]))


class HalfSarcomereBatch:
    """N independent half-sarcomeres advanced together.

    Args:
        params: one :class:`HalfSarcomereParams` for every cell, a sequence of
            them (one per cell; all on the same strain grid), or a preset name.
        n_cells: number of cells when ``params`` is a single set (default 1).
        initial_length_nm: starting half-sarcomere length(s), nm; default the
            optimal length L0 (1160 nm for the thesis filaments).
        backend: ``"auto"`` (default: numba if installed, else numpy), ``"numpy"``
            or ``"numba"``; see :func:`resolve_backend`.
    """

    def __init__(self, params: HalfSarcomereParams | Sequence[HalfSarcomereParams] | str
                 = "thesis", n_cells: int | None = None,
                 initial_length_nm: float | Sequence[float] | None = None,
                 backend: str = "auto") -> None:
        if isinstance(params, str):
            params = preset(params)
        if isinstance(params, HalfSarcomereParams):
            n = 1 if n_cells is None else int(n_cells)
            if n < 1:
                raise ParameterError(f"n_cells={n_cells!r} must be >= 1")
            plist = [params] * n
        else:
            plist = list(params)
            if not plist:
                raise ParameterError("params: need at least one parameter set")
            if n_cells is not None and n_cells != len(plist):
                raise ParameterError(
                    f"n_cells={n_cells!r} does not match {len(plist)} parameter sets")
        for p in plist:
            if not isinstance(p, HalfSarcomereParams):
                raise ParameterError(f"params: {p!r} is not a HalfSarcomereParams")
            if (p.x_min_nm, p.dx_nm, p.n_bins) != (plist[0].x_min_nm, plist[0].dx_nm,
                                                   plist[0].n_bins):
                raise ParameterError(
                    "params: every cell of a batch must use the same strain grid "
                    "(x_min_nm, x_max_nm, dx_nm)")
        self._params = tuple(plist)
        self._backend = resolve_backend(backend)
        self._kern = _load_kernels() if self._backend == "numba" else None
        self._build_constants()
        self._kinetics_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        if initial_length_nm is None:
            self._initial_length = np.array([p.optimal_length_nm for p in plist])
        else:
            self._initial_length = self._vector(initial_length_nm, "initial_length_nm")
            self._check_lengths(self._initial_length, "initial_length_nm")
        self.reset()

    # ----------------------------------------------------------------- set-up
    def _build_constants(self) -> None:
        ps = self._params
        self.n_cells = len(ps)
        self.x_nm = strain_grid_nm(ps[0])
        self.dx_nm = ps[0].dx_nm
        arr = lambda name: np.array([getattr(p, name) for p in ps], dtype=np.float64)  # noqa: E731
        self._thin = arr("thin_filament_nm")
        self._thick = arr("thick_filament_nm")
        self._max_overlap = self._thick - arr("bare_zone_nm")
        self._falloff = arr("overlap_falloff_per_nm")
        self._K = np.array([p.force_per_nm_N_per_m2 for p in ps])
        self._xps = arr("x_ps_nm")
        self._compliance = arr("compliance_factor")
        self._min_length = arr("min_length_nm")
        self._passive_code = np.array([_PASSIVE_CODES[p.passive_mode] for p in ps])
        self._kp = arr("k_passive_N_per_m2_per_nm")
        self._Ls = arr("passive_slack_length_nm")
        self._sigma = arr("passive_sigma_N_per_m2")
        self._lscale = arr("passive_length_scale_nm")
        self._offset = arr("passive_offset_N_per_m2")
        self._ftol = arr("force_tolerance_N_per_m2")
        self._min_bound = arr("slack_min_bound_fraction")
        rates = [rates_per_s(p) for p in ps]
        self._f = np.array([r[0] for r in rates])
        self._g = np.array([r[1] for r in rates])
        # moment arm of each bin for the force sum: x + x_ps, nm
        self._xv = self.x_nm[None, :] + self._xps[:, None]
        self._any_passive = bool(np.any(self._passive_code != 0))
        self._C_cache: dict[float, np.ndarray] = {}
        self._last_out: tuple | None = None
        if self._kern is not None:
            k = self._kern
            base = np.zeros((self.n_cells, k.C_XV + self.x_nm.size))
            for col, v in ((k.P_THIN, self._thin), (k.P_THICK, self._thick),
                           (k.P_MAXOV, self._max_overlap), (k.P_FALLOFF, self._falloff),
                           (k.P_K, self._K), (k.P_C, self._compliance),
                           (k.P_MINL, self._min_length), (k.P_PCODE, self._passive_code),
                           (k.P_KP, self._kp), (k.P_LS, self._Ls), (k.P_SIGMA, self._sigma),
                           (k.P_LSCALE, self._lscale), (k.P_OFFSET, self._offset),
                           (k.P_DX, np.full(self.n_cells, self.dx_nm)),
                           (k.P_FTOL, self._ftol), (k.P_MINFB, self._min_bound)):
                base[:, col] = v
            base[:, k.C_XV:] = self._xv
            self._C_base = base

    @property
    def backend(self) -> str:
        """The backend in use: ``"numpy"`` or ``"numba"``."""
        return self._backend

    @property
    def params(self) -> tuple[HalfSarcomereParams, ...]:
        """The parameter set of each cell."""
        return self._params

    def reset(self, length_nm: float | Sequence[float] | None = None) -> None:
        """Return to rest: no heads bound, activation 0, time 0, at the initial length (nm)."""
        if length_nm is not None:
            self._initial_length = self._vector(length_nm, "length_nm")
            self._check_lengths(self._initial_length, "length_nm")
        nb = self.x_nm.size
        self._n = np.zeros((self.n_cells, nb))
        self._L = np.maximum(self._initial_length.copy(), self._min_length)
        self._Lcmd = self._initial_length.copy()
        self._fact = np.zeros(self.n_cells)
        self._time_s = 0.0
        self._steps = 0
        self._last = self._outputs(self._n, self._L)
        self._pack()

    # ------------------------------------------------------------- accessors
    @property
    def bound_distribution(self) -> np.ndarray:
        """n[cell, bin]: fraction of all heads bound at each strain bin (a copy)."""
        return self._n.copy()

    @property
    def hs_length_nm(self) -> np.ndarray:
        """Current half-sarcomere lengths, nm (a copy)."""
        return self._L.copy()

    @property
    def time_s(self) -> float:
        """Model time, s (sum of the dt of all steps since reset)."""
        return self._time_s

    @property
    def step_count(self) -> int:
        """Steps taken since reset."""
        return self._steps

    @property
    def last(self) -> BatchStepResult:
        """The outputs of the last step (or of the rest state after reset)."""
        if self._last is None:  # after a HalfSarcomere fast step: built on demand
            _, F, Fa, Fp, fb, fo, L = self._last_out[:7]
            self._last = BatchStepResult(
                time_s=self._time_s, force=np.array([F]), force_active=np.array([Fa]),
                force_passive=np.array([Fp]), f_bound=np.array([fb]),
                f_overlap=np.array([fo]), hs_length=np.array([L]),
                cmd_length=self._Lcmd.copy(), f_act=self._fact.copy(),
                slack=np.array([L != self._Lcmd[0]]))
        return self._last

    def rates_per_s(self) -> tuple[np.ndarray, np.ndarray]:
        """(f, g): attachment and detachment rates, s^-1, shape (N, n_bins) (copies)."""
        return self._f.copy(), self._g.copy()

    def get_state(self) -> dict[str, Any]:
        """Everything :meth:`set_state` needs to continue bit-identically (copies)."""
        return {
            "n": self._n.copy(), "hs_length_nm": self._L.copy(),
            "cmd_length_nm": self._Lcmd.copy(), "f_act": self._fact.copy(),
            "initial_length_nm": self._initial_length.copy(),
            "time_s": self._time_s, "step_count": self._steps,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state` (of a batch of the same shape)."""
        n = np.array(state["n"], dtype=np.float64)
        if n.shape != self._n.shape:
            raise ModelInputError(
                f"state n has shape {n.shape}, this batch needs {self._n.shape}")
        vectors = {}
        for key in ("hs_length_nm", "cmd_length_nm", "f_act", "initial_length_nm"):
            v = np.array(state[key], dtype=np.float64).reshape(-1)
            if v.shape != (self.n_cells,):
                raise ModelInputError(f"state {key} has shape {v.shape}, need ({self.n_cells},)")
            vectors[key] = v.copy()
        if not (np.all(np.isfinite(n)) and np.all(n >= 0)):
            raise ModelInputError("state n must be finite and >= 0")
        self._n = n.copy()
        self._L = vectors["hs_length_nm"]
        self._Lcmd = vectors["cmd_length_nm"]
        self._fact = vectors["f_act"]
        self._initial_length = vectors["initial_length_nm"]
        self._time_s = float(state["time_s"])
        self._steps = int(state["step_count"])
        self._last = self._outputs(self._n, self._L)
        self._pack()

    # ---------------------------------------------------------------- physics
    def overlap(self, length_nm: np.ndarray | float) -> np.ndarray:
        """Filament overlap fraction f_overlap at half-sarcomere length(s), nm."""
        L = np.broadcast_to(np.asarray(length_nm, dtype=np.float64), (self.n_cells,))
        long = np.clip((self._thin + self._thick - L) / self._max_overlap, 0.0, 1.0)
        short = np.maximum(0.0, 1.0 + self._falloff * (L - self._thin))
        return np.where(L >= self._thin, long, short)

    def passive_force(self, length_nm: np.ndarray | float) -> np.ndarray:
        """Passive force at length(s), including the constant offset, N m^-2."""
        L = np.broadcast_to(np.asarray(length_nm, dtype=np.float64), (self.n_cells,))
        if not self._any_passive:
            return self._offset.copy()
        # no passive force below the slack length (the thesis: passive force only at or
        # above that length; a spring that pushes would make a short half-sarcomere slack)
        d = np.maximum(L - self._Ls, 0.0)
        lin = self._kp * d
        expo = self._sigma * np.expm1(d / self._lscale)
        return self._offset + np.where(self._passive_code == 1, lin,
                                       np.where(self._passive_code == 2, expo, 0.0))

    def _passive_slope(self, L: np.ndarray) -> np.ndarray:
        """d(passive)/dL at L, N m^-2 nm^-1 (lower-bounds the passive change on shortening)."""
        if not self._any_passive:
            return np.zeros(self.n_cells)
        expo = self._sigma / self._lscale * np.exp((L - self._Ls) / self._lscale)
        slope = np.where(self._passive_code == 1, self._kp,
                         np.where(self._passive_code == 2, expo, 0.0))
        return np.where(L > self._Ls, slope, 0.0)

    def force_if_moved_to(self, length_nm: float | Sequence[float]) -> np.ndarray:
        """Total force (N m^-2) each cell would bear if moved now to length_nm, no kinetics."""
        L = self._vector(length_nm, "length_nm")
        p = self._compliance * (L - self._L) / self.dx_nm
        n = _shift_rows(self._n, p)
        return self._K * _rowdot(n, self._xv) + self.passive_force(L)

    def _kinetics(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        cached = self._kinetics_cache.get(dt)
        if cached is None:
            decay = np.exp(-self._g * dt)
            gain = self._f / self._g * (-np.expm1(-self._g * dt))
            total_gain = gain.sum(axis=1)
            if np.any(total_gain > 1.0):
                worst = float(total_gain.max())
                raise ModelInputError(
                    f"dt={dt!r} s is too long for these rates: attachment over one step "
                    f"would overfill the available sites (gain {worst:.3g} > 1); use a "
                    f"shorter dt")
            if len(self._kinetics_cache) > 16:
                self._kinetics_cache.clear()
            cached = self._kinetics_cache[dt] = (decay, gain)
        return cached

    def _outputs(self, n: np.ndarray, L: np.ndarray) -> BatchStepResult:
        active = self._K * _rowdot(n, self._xv)
        passive = self.passive_force(L)
        return BatchStepResult(
            time_s=self._time_s, force=active + passive, force_active=active,
            force_passive=passive, f_bound=n.sum(axis=1), f_overlap=self.overlap(L),
            hs_length=L.copy(), cmd_length=self._Lcmd.copy(), f_act=self._fact.copy(),
            slack=L != self._Lcmd)

    # ------------------------------------------------------------------- step
    def step(self, dt_s: float, f_act: float | Sequence[float],
             cmd_length_nm: float | Sequence[float]) -> BatchStepResult:
        """Advance every cell by dt_s (s) with activation f_act (0..1) and command (nm).

        ``f_act`` and ``cmd_length_nm`` are scalars (the same for every cell) or
        arrays of shape (N,). Invalid input raises :class:`ModelInputError` and
        leaves the state untouched.
        """
        dt = _check_dt(dt_s)
        fa = self._vector(f_act, "f_act")
        bad = ~((fa >= 0.0) & (fa <= 1.0))  # also catches NaN
        if np.any(bad):
            i = int(np.argmax(bad))
            raise ModelInputError(f"f_act={fa[i]!r} (cell {i}) must be finite and in [0, 1]")
        cmd = self._vector(cmd_length_nm, "cmd_length_nm")
        self._check_lengths(cmd, "cmd_length_nm")
        if self._kern is not None:
            return self._step_numba(dt, fa, cmd)
        decay, gain = self._kinetics(dt)

        n, L = self._n, self._L
        target = np.maximum(cmd, self._min_length)
        ds = target - L
        fb0 = n.sum(axis=1)
        F0 = self._K * _rowdot(n, self._xv) + self.passive_force(L)
        # F(s) >= F0 + s (K c f_bound + passive slope) for s < 0: where that
        # lower bound stays positive at the command, no root lies before it.
        # |F0| <= force tolerance counts as zero force (MODEL_SPEC "Slack").
        bound = F0 + ds * (self._K * self._compliance * fb0 + self._passive_slope(L))
        maybe = (F0 < -self._ftol) | ((ds < 0) & ((np.abs(F0) <= self._ftol) | (bound <= 0)))
        if np.any(maybe):
            # nothing bound and no passive force over the step's lengths (passive force
            # never falls with length): unloaded, the step is ordinary length control
            maybe &= ~self._unloaded(fb0, np.maximum(L, target))

        # ordinary length-control step for every cell
        fo = self.overlap(target)
        A = np.maximum(0.0, np.minimum(fa, fa * fo) - fb0)
        n_new = n * decay + gain * A[:, None]
        if np.any(ds != 0):
            n_new = _shift_rows(n_new, self._compliance * ds / self.dx_nm)
        L_new = target.copy()

        for i in np.flatnonzero(maybe):
            res = self._slack_step(i, n[i], L[i], F0[i], target[i], fa[i],
                                   decay[i], gain[i])
            if res is not None:
                n_new[i], L_new[i] = res

        self._n = n_new
        self._L = L_new
        self._Lcmd = cmd
        self._fact = fa
        self._time_s += dt
        self._steps += 1
        self._last = self._outputs(n_new, L_new)
        return self._last

    def run(self, dt_s: float, f_act: Any, cmd_length_nm: Any) -> dict[str, np.ndarray]:
        """Advance T steps of dt_s (s); the same as T calls of :meth:`step`, faster.

        ``f_act`` (0..1) and ``cmd_length_nm`` (nm) have shape (T,) (the same for
        every cell) or (T, N). Returns a dict of arrays of shape (T, N): the keys
        of :data:`RUN_COLUMNS` and ``t`` (s, time after each step, shape (T,)).
        The outputs and the final state are exactly those of stepping one at a
        time with the same backend. Every input is checked before the first
        step: invalid input raises :class:`ModelInputError` and leaves the state
        untouched. :attr:`last` is the last step's outputs afterwards.
        """
        dt = _check_dt(dt_s)
        fa = self._series(f_act, "f_act")
        cmd = self._series(cmd_length_nm, "cmd_length_nm")
        if fa.shape[0] != cmd.shape[0]:
            raise ModelInputError(
                f"f_act has {fa.shape[0]} steps but cmd_length_nm has {cmd.shape[0]}")
        T = fa.shape[0]
        bad = ~((fa >= 0.0) & (fa <= 1.0))
        if np.any(bad):
            k, i = np.argwhere(bad)[0]
            raise ModelInputError(
                f"f_act={float(fa[k, i])!r} (step {k}, cell {i}) must be finite and in [0, 1]")
        bad = ~(np.isfinite(cmd) & (cmd > 0))
        if np.any(bad):
            k, i = np.argwhere(bad)[0]
            raise ModelInputError(f"cmd_length_nm={float(cmd[k, i])!r} (step {k}, cell {i}) "
                                  "must be a finite length > 0 nm")
        N = self.n_cells
        out = {key: np.empty((T, N)) for key in RUN_COLUMNS}
        out["slack"] = np.empty((T, N), dtype=bool)
        if T == 0:
            out["t"] = np.empty(0)
            return out
        if self._kern is None:
            t = np.empty(T)
            for k in range(T):
                r = self.step(dt, fa[k], cmd[k])
                t[k] = r.time_s
                for key in RUN_COLUMNS:
                    out[key][k] = getattr(r, key)
            out["t"] = t
            return out
        kern = self._kern
        C = self._constants(dt)
        S = self._S.copy()
        res = np.empty((T, N, kern.N_OUT))
        status = kern.run_cells(S, C, fa, cmd, res)
        if status >= 0:
            raise ModelInputError(
                f"cell {status // T}: no length within 1e7 nm bears zero force")
        for j, key in enumerate(kern.OUT_NAMES):
            out[key] = res[:, :, j] != 0 if key == "slack" else res[:, :, j].copy()
        out["cmd_length"] = cmd
        out["f_act"] = fa
        steps = np.full(T + 1, dt)
        steps[0] = self._time_s
        t = np.add.accumulate(steps)[1:]  # sequential, as time_s += dt each step
        out["t"] = t
        self._bind(S)
        self._time_s = float(t[-1])
        self._steps += T
        self._last = BatchStepResult(
            time_s=self._time_s, force=out["force"][-1].copy(),
            force_active=out["force_active"][-1].copy(),
            force_passive=out["force_passive"][-1].copy(),
            f_bound=out["f_bound"][-1].copy(), f_overlap=out["f_overlap"][-1].copy(),
            hs_length=out["hs_length"][-1].copy(), cmd_length=cmd[-1].copy(),
            f_act=fa[-1].copy(), slack=out["slack"][-1].copy())
        return out

    # -------------------------------------------------------- numba backend
    def _pack(self) -> None:
        """Numba backend: gather the state into one array S, n, L, ... become views of it."""
        if self._kern is None:
            return
        k = self._kern
        S = np.zeros((self.n_cells, k.S_N + self.x_nm.size))
        S[:, 0] = self._L
        S[:, 1] = self._Lcmd
        S[:, 2] = self._fact
        S[:, k.S_N:] = self._n
        self._bind(S)

    def _bind(self, S: np.ndarray) -> None:
        self._S = S
        self._L = S[:, 0]
        self._Lcmd = S[:, 1]
        self._fact = S[:, 2]
        self._n = S[:, self._kern.S_N:]

    def _constants(self, dt: float) -> np.ndarray:
        """Numba backend: the constants array of the kernels for this dt (validated, cached)."""
        C = self._C_cache.get(dt)
        if C is None:
            decay, gain = self._kinetics(dt)
            tiny = self._kern.TINY  # subnormal constants flushed: see kernels._kinetics
            decay = np.where(decay < tiny, 0.0, decay)
            gain = np.where(gain < tiny, 0.0, gain)
            C = np.ascontiguousarray(np.concatenate([self._C_base, decay, gain], axis=1))
            if len(self._C_cache) > 16:
                self._C_cache.clear()
            self._C_cache[dt] = C
        return C

    def _step_numba(self, dt: float, fa: np.ndarray, cmd: np.ndarray) -> BatchStepResult:
        kern = self._kern
        C = self._constants(dt)
        S_out = np.empty_like(self._S)
        res = np.empty((self.n_cells, kern.N_OUT))
        bad = kern.step_cells(self._S, C, fa, cmd, S_out, res)
        if bad >= 0:
            raise ModelInputError(f"cell {bad}: no length within 1e7 nm bears zero force")
        self._bind(S_out)
        self._time_s += dt
        self._steps += 1
        o = res.T.copy()
        self._last = BatchStepResult(
            time_s=self._time_s, force=o[0], force_active=o[1], force_passive=o[2],
            f_bound=o[3], f_overlap=o[4], hs_length=o[5], cmd_length=cmd, f_act=fa,
            slack=o[6] != 0)
        return self._last

    # ------------------------------------------------------------------ slack
    def _cell_force(self, i: int, n_row: np.ndarray, L: float, s: float) -> float:
        """Total force of cell i's distribution n_row, at length L, moved by s nm."""
        p = self._compliance[i] * s / self.dx_nm
        shifted = _shift_row(n_row, p) if s != 0.0 else n_row
        active = self._K[i] * float(np.dot(shifted, self._xv[i]))
        return active + float(self.passive_force(L + s)[i])

    def _find_zero(self, i: int, n_row: np.ndarray, L: float, F_now: float,
                   s_limit: float) -> float | None:
        """The length change s (nm) at which cell i's force first reaches zero.

        Searches away from s = 0: towards shortening when F_now > 0, returning
        None if the force stays positive down to ``s_limit`` (<= 0); towards
        lengthening when F_now < 0, without limit. The bracket is built by
        stepping over the breakpoints of the piecewise-linear F(s) (every shift
        of one bin), so the root found is the sign change nearest s = 0, never
        the false zero that appears once all heads have left the grid. Inside the
        bracket an Illinois false-position iteration narrows it to
        ROOT_TOLERANCE_NM and the end with force >= 0 is returned.
        """
        tol = self._ftol[i]
        if abs(F_now) <= tol:  # zero within the force tolerance
            return 0.0
        h = self.dx_nm / self._compliance[i]
        f = lambda s: self._cell_force(i, n_row, L, s)  # noqa: E731
        if F_now > 0:
            prev_s, prev_F = 0.0, F_now
            m = 1
            while True:
                s = -m * h
                if s <= s_limit:
                    s = s_limit
                Fs = f(s)
                if Fs <= 0:
                    return _illinois(f, s, Fs, prev_s, prev_F, tol)
                if s == s_limit:
                    return None
                prev_s, prev_F = s, Fs
                m += 1
        # F_now < 0: lengthening side; beyond the grid only passive force is left
        prev_s, prev_F = 0.0, F_now
        exhausted = (self.x_nm.size + 1) * h
        s, step = h, h
        while s < 1e7:
            Fs = f(s)
            if Fs >= 0:
                return _illinois(f, prev_s, prev_F, s, Fs, tol)
            prev_s, prev_F = s, Fs
            if s >= exhausted:
                step *= 2.0
            s += step
        raise ModelInputError(  # pragma: no cover - needs a passive force that never rises
            f"cell {i}: no length within 1e7 nm bears zero force")

    def _slack_step(self, i: int, n_row: np.ndarray, L: float, F0: float, target: float,
                    fa: float, decay: np.ndarray, gain: np.ndarray
                    ) -> tuple[np.ndarray, float] | None:
        """The slack form of a step for cell i, or None if the step is ordinary."""
        ds = target - L
        tol = self._ftol[i]
        if F0 > tol:
            s0 = self._find_zero(i, n_row, L, F0, ds)
            if s0 is None:
                return None
        elif F0 >= -tol:  # zero force within the tolerance
            if ds >= 0:
                return None
            s0 = 0.0
        else:
            s0 = self._find_zero(i, n_row, L, F0, -math.inf)
            if L + s0 <= target:
                return None
        L1 = L + s0
        c = self._compliance[i]
        n1 = _shift_row(n_row, c * s0 / self.dx_nm) if s0 != 0.0 else n_row
        fo1 = float(self.overlap(L1)[i])
        A1 = max(0.0, min(fa, fa * fo1) - float(n1.sum()))
        n2 = n1 * decay + gain * A1
        F1 = self._cell_force(i, n2, L1, 0.0)
        s1 = self._find_zero(i, n2, L1, F1, target - L1)
        L_new = target if s1 is None else max(L1 + s1, target)
        n3 = _shift_row(n2, c * (L_new - L1) / self.dx_nm) if L_new != L1 else n2
        return n3, L_new

    def _unloaded(self, f_bound: np.ndarray, L_max: np.ndarray) -> np.ndarray:
        """Cells that bear no force at any length up to L_max (nm): MODEL_SPEC "Nothing bound".

        f_bound below slack_min_bound_fraction and no passive force at L_max
        (passive force never falls with length, so none at any shorter length).
        """
        return (f_bound < self._min_bound) & (self.passive_force(L_max) == 0.0)

    # ---------------------------------------------------------------- helpers
    def _vector(self, value: Any, name: str) -> np.ndarray:
        try:
            v = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ModelInputError(f"{name}={value!r} is not a number") from None
        if v.ndim == 0:
            return np.full(self.n_cells, float(v))
        v = v.reshape(-1)
        if v.shape != (self.n_cells,):
            raise ModelInputError(
                f"{name} has {v.size} values, the batch has {self.n_cells} cells")
        return v.copy()

    def _series(self, value: Any, name: str) -> np.ndarray:
        """A (T,) or (T, N) input as a C-contiguous float64 (T, N) array (a copy)."""
        try:
            v = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ModelInputError(f"{name}={value!r} is not a series of numbers") from None
        if v.ndim == 1:
            v = v[:, None]
        if v.ndim != 2 or v.shape[1] not in (1, self.n_cells):
            raise ModelInputError(
                f"{name} has shape {v.shape}; need (T,) or (T, {self.n_cells})")
        return np.ascontiguousarray(np.broadcast_to(v, (v.shape[0], self.n_cells)))

    @staticmethod
    def _check_lengths(v: np.ndarray, name: str) -> None:
        bad = ~(np.isfinite(v) & (v > 0))
        if np.any(bad):
            i = int(np.argmax(bad))
            raise ModelInputError(f"{name}={v[i]!r} (cell {i}) must be a finite length > 0 nm")


class HalfSarcomere:
    """One half-sarcomere with scalar inputs and outputs.

    Args:
        params: a :class:`HalfSarcomereParams` or a preset name (default ``"thesis"``).
        initial_length_nm: the resting length after construction and :meth:`reset`, nm.
        backend: ``"auto"`` (default), ``"numpy"`` or ``"numba"``, as for
            :class:`HalfSarcomereBatch`.

    Example::

        hs = HalfSarcomere()
        for _ in range(1000):
            out = hs.step(1e-3, 1.0, 1160.0)
        out.force, out.f_bound   # ~1.62e5 N m^-2, ~0.974
    """

    def __init__(self, params: HalfSarcomereParams | str = "thesis",
                 initial_length_nm: float | None = None, backend: str = "auto") -> None:
        self._batch = HalfSarcomereBatch(params, 1, initial_length_nm, backend=backend)
        # numba backend: dt (s) -> (kernel constants, dt as float) for the fast step path
        self._fast: dict[float, tuple[np.ndarray, float]] = {}

    @property
    def backend(self) -> str:
        """The backend in use: ``"numpy"`` or ``"numba"``."""
        return self._batch.backend

    @property
    def step_count(self) -> int:
        """Steps taken since reset."""
        return self._batch.step_count

    @property
    def params(self) -> HalfSarcomereParams:
        """The parameter set."""
        return self._batch.params[0]

    @property
    def x_nm(self) -> np.ndarray:
        """The strain grid, nm."""
        return self._batch.x_nm

    @property
    def bound_distribution(self) -> np.ndarray:
        """n[bin]: fraction of all heads bound at each strain bin (a copy)."""
        return self._batch.bound_distribution[0]

    @property
    def hs_length_nm(self) -> float:
        """Current half-sarcomere length, nm."""
        return float(self._batch.hs_length_nm[0])

    @property
    def time_s(self) -> float:
        """Model time, s."""
        return self._batch.time_s

    @property
    def last(self) -> StepResult:
        """Outputs of the last step (or of the rest state)."""
        return self._batch.last.cell(0)

    def rates_per_s(self) -> tuple[np.ndarray, np.ndarray]:
        """(f, g) on the strain grid, s^-1."""
        f, g = self._batch.rates_per_s()
        return f[0], g[0]

    def step(self, dt_s: float, f_act: float, cmd_length_nm: float) -> StepResult:
        """Advance by dt_s (s) with activation f_act (0..1) and command length (nm)."""
        b = self._batch
        # numba fast path, one kernel call: a dt seen before (its constants cached in
        # self._fast) and numbers the compiled signature accepts; the kernel checks the
        # ranges. Anything else (first step with a dt, other types, invalid values, a
        # failed root search) takes the general, validating path below.
        try:
            fast = self._fast.get(dt_s)
        except TypeError:  # unhashable dt_s
            fast = None
        if fast is not None:
            try:
                r = b._kern.step_one(b._S, fast[0], f_act, cmd_length_nm)
            except TypeError:
                r = _NOT_STEPPED
            if r[0] == 0:
                b._time_s += fast[1]
                b._steps += 1
                b._last = None
                b._last_out = r
                res = _new_object(StepResult)
                _set_attr(res, "__dict__", {
                    "time_s": b._time_s, "force": r[1], "force_active": r[2],
                    "force_passive": r[3], "f_bound": r[4], "f_overlap": r[5],
                    "hs_length": r[6], "cmd_length": r[8], "f_act": r[7],
                    "slack": r[6] != r[8]})
                return res
        for name, value in (("f_act", f_act), ("cmd_length_nm", cmd_length_nm)):
            if np.ndim(value) != 0:
                raise ModelInputError(f"{name}={value!r} must be a scalar")
        out = b.step(dt_s, f_act, cmd_length_nm).cell(0)
        if b._kern is not None and fast is None:
            dt = _check_dt(dt_s)
            if len(self._fast) > 16:
                self._fast.clear()
            self._fast[dt] = (b._constants(dt), dt)
        return out

    def run(self, dt_s: float, f_act: Any, cmd_length_nm: Any) -> dict[str, np.ndarray]:
        """T steps at once (see :meth:`HalfSarcomereBatch.run`): arrays of shape (T,)."""
        out = self._batch.run(dt_s, f_act, cmd_length_nm)
        return {key: (v if key == "t" else v[:, 0]) for key, v in out.items()}

    def force_if_moved_to(self, length_nm: float) -> float:
        """Total force (N m^-2) if the length changed to length_nm now, no kinetics."""
        return float(self._batch.force_if_moved_to(length_nm)[0])

    def overlap(self, length_nm: float) -> float:
        """f_overlap at a length, nm."""
        return float(self._batch.overlap(length_nm)[0])

    def reset(self, length_nm: float | None = None) -> None:
        """Back to rest (no heads bound, activation 0, time 0) at the initial or given length."""
        self._batch.reset(length_nm)

    def get_state(self) -> dict[str, Any]:
        """A state that :meth:`set_state` restores bit-identically."""
        return self._batch.get_state()

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""
        self._batch.set_state(state)


# ----------------------------------------------------------------- numerics
def _check_dt(dt_s: Any) -> float:
    try:
        dt = float(dt_s)
    except (TypeError, ValueError):
        raise ModelInputError(f"dt_s={dt_s!r} is not a number") from None
    if not (math.isfinite(dt) and dt > 0):
        raise ModelInputError(f"dt_s={dt_s!r} must be a finite time step > 0 s")
    return dt


def _rowdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def _shift_rows(n: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Shift each row i of n by p[i] bins (linear interpolation, zero outside the grid).

    out[j] = (1 - w) n[j - k] + w n[j - k - 1] with k = floor(p), w = p - k:
    the value at x_j - p dx, so mass and first moment are conserved except for
    what leaves the grid.
    """
    nb = n.shape[1]
    k = np.floor(p)
    w = (p - k)[:, None]
    k = k.astype(np.int64)[:, None]
    idx = np.arange(nb)[None, :] - k
    a = np.take_along_axis(n, np.clip(idx, 0, nb - 1), axis=1)
    a = np.where((idx >= 0) & (idx < nb), a, 0.0)
    idx = idx - 1
    b = np.take_along_axis(n, np.clip(idx, 0, nb - 1), axis=1)
    b = np.where((idx >= 0) & (idx < nb), b, 0.0)
    return (1.0 - w) * a + w * b


def _shift_row(row: np.ndarray, p: float) -> np.ndarray:
    return _shift_rows(row[None, :], np.array([p]))[0]


def _illinois(f, a: float, fa: float, b: float, fb: float, tol: float = 0.0) -> float:
    """Bracketed root of f on [a, b] (fa and fb of opposite signs or zero).

    Illinois false position; stops when the bracket is narrower than
    ROOT_TOLERANCE_NM or |f| <= tol (the force tolerance: zero force), and
    returns the end with f >= 0.
    """
    if a > b:
        a, fa, b, fb = b, fb, a, fa
    if abs(fa) <= tol:
        return a
    if abs(fb) <= tol:
        return b
    side = 0
    for _ in range(200):
        if b - a <= ROOT_TOLERANCE_NM:
            break
        c = (a * fb - b * fa) / (fb - fa)
        if not (a < c < b):
            c = 0.5 * (a + b)
        fc = f(c)
        if abs(fc) <= tol:
            return c
        if (fc > 0) == (fb > 0):
            b, fb = c, fc
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = c, fc
            if side == 1:
                fb *= 0.5
            side = 1
    return a if fa >= 0 else b
