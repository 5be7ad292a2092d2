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
would bear zero total force, is found by a bracketed root search (a force within
``force_tolerance_N_per_m2`` counts as zero: L_zero is the current length). If the
command is shorter than L_zero the step is slack (with ``slack_only_when_shortened``,
the default, only if the command is also shorter than the current length: a held or
lengthened muscle bears a negative force at its command): move to L_zero, run the kinetics
without a shift, find L_zero again, set L = max(L_zero, command) and shift by the
difference. With (almost) nothing bound (f_bound < ``slack_min_bound_fraction``)
and no passive force over the step's lengths the half-sarcomere is unloaded and
follows the command. The length never falls below ``min_length_nm``; ``slack`` is
reported whenever the half-sarcomere length differs from the command.

Backends (:mod:`xbridge_ros.core.backends`): the batch validates the inputs and
keeps the books (time, step count, last outputs) once, in :meth:`~HalfSarcomereBatch.step`
and :meth:`~HalfSarcomereBatch.run`, and hands the step to the backend chosen at
construction: numpy code (the reference) or the numba-compiled kernels
(:mod:`xbridge_ros.core.kernels`, the same algorithm operation for operation, one
loop over cells and bins). Both classes take ``backend="auto"`` (numba when it is
installed, else numpy; the environment variable ``XBRIDGE_ROS_BACKEND`` set to
``numpy`` or ``numba`` overrides what ``auto`` picks), ``"numpy"`` or ``"numba"``.
The backends agree to rounding (about 1e-13 relative); each is bit-for-bit repeatable, and
:meth:`HalfSarcomereBatch.get_state` / :meth:`~HalfSarcomereBatch.set_state`
continue bit-identically within a backend.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import validation as check
from .backends import CellConstants, make_backend
from .numerics import OUT_NAMES, ROOT_TOLERANCE_NM  # noqa: F401  (re-exported)
from .params import HalfSarcomereParams, ParameterError, preset
from .validation import ModelInputError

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


# HalfSarcomereBatch.step_single builds its StepResult without the frozen-dataclass
# __init__ (object.__new__ and the instance dict set at once: a third of the cost)
_new_object = object.__new__
_set_attr = object.__setattr__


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
        self._cells = CellConstants(self._params)
        self.n_cells = self._cells.n_cells
        self.x_nm = self._cells.x_nm
        self.dx_nm = self._cells.dx_nm
        self._impl = make_backend(resolve_backend(backend), self._cells)
        self._step_one = self._impl.step_one  # the single-cell fast path (step_single)
        if initial_length_nm is None:
            self._initial_length = np.array([p.optimal_length_nm for p in plist])
        else:
            self._initial_length = check.vector(initial_length_nm, "initial_length_nm",
                                                self.n_cells)
            check.check_lengths(self._initial_length, "initial_length_nm")
        self.reset()

    @property
    def backend(self) -> str:
        """The backend in use: ``"numpy"`` or ``"numba"``."""
        return self._impl.name

    @property
    def params(self) -> tuple[HalfSarcomereParams, ...]:
        """The parameter set of each cell."""
        return self._params

    def reset(self, length_nm: float | Sequence[float] | None = None) -> None:
        """Return to rest: no heads bound, activation 0, time 0, at the initial length (nm)."""
        if length_nm is not None:
            self._initial_length = check.vector(length_nm, "length_nm", self.n_cells)
            check.check_lengths(self._initial_length, "length_nm")
        n = np.zeros((self.n_cells, self.x_nm.size))
        L = np.maximum(self._initial_length.copy(), self._cells.min_length)
        self._load(n, L, self._initial_length.copy(), np.zeros(self.n_cells), 0.0, 0,
                   self._cells.initial_off.copy(), L.copy())

    def _load(self, n: np.ndarray, L: np.ndarray, L_cmd: np.ndarray, f_act: np.ndarray,
              time_s: float, steps: int, f_off: np.ndarray | None = None,
              L_t: np.ndarray | None = None) -> None:
        self._impl.load(n, L, L_cmd, f_act, f_off, L_t)
        self._time_s = time_s
        self._steps = steps
        out = self._cells.outputs(n, L, L_cmd)
        if self._cells.any_titin:
            Ft = self._cells.titin_force(L, f_act * self._cells.titin_k, self._impl.L_t)
            out = (out[0] + Ft, out[1], out[2] + Ft) + tuple(out[3:])
        self._last = self._result(out, L_cmd.copy(), f_act.copy())

    # ------------------------------------------------------------- accessors
    @property
    def bound_distribution(self) -> np.ndarray:
        """n[cell, bin]: fraction of all heads bound at each strain bin (a copy)."""
        return self._impl.n.copy()

    @property
    def hs_length_nm(self) -> np.ndarray:
        """Current half-sarcomere lengths, nm (a copy)."""
        return self._impl.L.copy()

    @property
    def off_fraction(self) -> np.ndarray:
        """f_off per cell: the fraction of heads in the myosin OFF state (docs/model.md;
        0 where the OFF state is off), a copy."""
        return self._impl.f_off.copy()

    @property
    def titin_anchor_nm(self) -> np.ndarray:
        """The active-titin anchor length L_t per cell, nm (docs/model.md), a copy."""
        return self._impl.L_t.copy()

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
        if self._last is None and isinstance(self._last_out, np.ndarray):
            # after a run_held kernel call: its last rows (N, N_OUT), built on demand
            cols = self._last_out.T.copy()
            self._last = self._result(
                (cols[0], cols[1], cols[2], cols[3], cols[4], cols[5], cols[6] != 0),
                self._impl.L_cmd.copy(), self._impl.f_act.copy())
        elif self._last is None:  # after a step_single fast step: built on demand
            _, F, Fa, Fp, fb, fo, L = self._last_out[:7]
            L_cmd = self._impl.L_cmd.copy()
            self._last = BatchStepResult(
                time_s=self._time_s, force=np.array([F]), force_active=np.array([Fa]),
                force_passive=np.array([Fp]), f_bound=np.array([fb]),
                f_overlap=np.array([fo]), hs_length=np.array([L]),
                cmd_length=L_cmd, f_act=self._impl.f_act.copy(),
                slack=np.array([L != L_cmd[0]]))
        return self._last

    def rates_per_s(self) -> tuple[np.ndarray, np.ndarray]:
        """(f, g): attachment and detachment rates, s^-1, shape (N, n_bins) (copies)."""
        return self._cells.f.copy(), self._cells.g.copy()

    def get_state(self) -> dict[str, Any]:
        """Everything :meth:`set_state` needs to continue bit-identically (copies)."""
        impl = self._impl
        state = {
            "n": impl.n.copy(), "hs_length_nm": impl.L.copy(),
            "cmd_length_nm": impl.L_cmd.copy(), "f_act": impl.f_act.copy(),
            "initial_length_nm": self._initial_length.copy(),
            "time_s": self._time_s, "step_count": self._steps,
        }
        # the extensions' state only where one is on: the state of every other model
        # (and of every recording made before) keeps its keys
        if self._cells.any_off:
            state["f_off"] = impl.f_off.copy()
        if self._cells.any_titin:
            state["titin_anchor_nm"] = impl.L_t.copy()
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state` (of a batch of the same shape)."""
        n = np.array(state["n"], dtype=np.float64)
        shape = (self.n_cells, self.x_nm.size)
        if n.shape != shape:
            raise ModelInputError(f"state n has shape {n.shape}, this batch needs {shape}")
        vectors = {}
        keys = ["hs_length_nm", "cmd_length_nm", "f_act", "initial_length_nm"]
        keys += [k for k in ("f_off", "titin_anchor_nm") if k in state]
        for key in keys:
            v = np.array(state[key], dtype=np.float64).reshape(-1)
            if v.shape != (self.n_cells,):
                raise ModelInputError(f"state {key} has shape {v.shape}, need ({self.n_cells},)")
            vectors[key] = v.copy()
        if not (np.all(np.isfinite(n)) and np.all(n >= 0)):
            raise ModelInputError("state n must be finite and >= 0")
        f_off = vectors.get("f_off")
        if f_off is not None and not np.all((f_off >= 0) & (f_off <= 1)):
            raise ModelInputError("state f_off must be in [0, 1]")
        self._initial_length = vectors["initial_length_nm"]
        self._load(n, vectors["hs_length_nm"], vectors["cmd_length_nm"], vectors["f_act"],
                   float(state["time_s"]), int(state["step_count"]), f_off,
                   vectors.get("titin_anchor_nm"))

    # ---------------------------------------------------------------- physics
    def overlap(self, length_nm: np.ndarray | float) -> np.ndarray:
        """Filament overlap fraction f_overlap at half-sarcomere length(s), nm."""
        return self._cells.overlap(length_nm)

    def passive_force(self, length_nm: np.ndarray | float) -> np.ndarray:
        """Passive force at length(s), including the constant offset, N m^-2."""
        return self._cells.passive_force(length_nm)

    def force_if_moved_to(self, length_nm: float | Sequence[float]) -> np.ndarray:
        """Total force (N m^-2) each cell would bear if moved now to length_nm, no kinetics."""
        L = check.vector(length_nm, "length_nm", self.n_cells)
        return self._cells.force_if_moved(self._impl.n, self._impl.L, L)

    # ------------------------------------------------------------------- step
    def step(self, dt_s: float, f_act: float | Sequence[float],
             cmd_length_nm: float | Sequence[float]) -> BatchStepResult:
        """Advance every cell by dt_s (s) with activation f_act (0..1) and command (nm).

        ``f_act`` and ``cmd_length_nm`` are scalars (the same for every cell) or
        arrays of shape (N,). Invalid input raises :class:`ModelInputError` and
        leaves the state untouched.
        """
        dt = check.time_step_s(dt_s)
        fa = check.vector(f_act, "f_act", self.n_cells)
        check.check_fractions(fa, "f_act")
        cmd = check.vector(cmd_length_nm, "cmd_length_nm", self.n_cells)
        check.check_lengths(cmd, "cmd_length_nm")
        out = self._impl.step(dt, fa, cmd)
        self._time_s += dt
        self._steps += 1
        self._last = self._result(out, cmd, fa)
        return self._last

    def step_single(self, dt_s: float, f_act: float, cmd_length_nm: float) -> StepResult:
        """One step of a one-cell batch with scalar inputs, as a :class:`StepResult`.

        The same step as :meth:`step`; with the numba backend, from the second step
        with a dt on, numbers the kernel accepts take one kernel call (the kernel
        checks their ranges), anything else (a new dt, other types, invalid values,
        a failed root search) the validating path. :class:`HalfSarcomere` steps
        through this.
        """
        r = self._step_one(dt_s, f_act, cmd_length_nm)
        if r[0] == 0:
            self._time_s += r[9]
            self._steps += 1
            self._last = None
            self._last_out = r
            return _step_result(self._time_s, r[1], r[2], r[3], r[4], r[5], r[6], r[8], r[7])
        if self.n_cells != 1:
            raise ModelInputError(f"step_single steps a one-cell batch, this one has "
                                  f"{self.n_cells} cells")
        check.scalar(f_act, "f_act")
        check.scalar(cmd_length_nm, "cmd_length_nm")
        out = self.step(dt_s, f_act, cmd_length_nm).cell(0)
        self._impl.prepare_step_one(check.time_step_s(dt_s))
        return out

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
        dt = check.time_step_s(dt_s)
        fa = check.series(f_act, "f_act", self.n_cells)
        cmd = check.series(cmd_length_nm, "cmd_length_nm", self.n_cells)
        check.check_series(fa, cmd)
        T, N = fa.shape
        if T == 0:
            out = {key: np.empty((0, N)) for key in RUN_COLUMNS}
            out["slack"] = np.empty((0, N), dtype=bool)
            out["t"] = np.empty(0)
            return out
        res = self._impl.run(dt, fa, cmd)
        res["cmd_length"] = cmd
        res["f_act"] = fa
        out = {key: res[key] for key in RUN_COLUMNS}
        steps = np.full(T + 1, dt)
        steps[0] = self._time_s
        out["t"] = np.add.accumulate(steps)[1:]  # sequential, as time_s += dt each step
        self._time_s = float(out["t"][-1])
        self._steps += T
        self._last = self._result(tuple(out[key][-1].copy() for key in OUT_NAMES),
                                  cmd[-1].copy(), fa[-1].copy())
        return out

    def run_held(self, dt_s: float, f_act: float | Sequence[float],
                 cmd_length_nm: float | Sequence[float], n_steps: int) -> np.ndarray:
        """n_steps steps of dt_s (s) with f_act (0..1) and cmd_length_nm (nm) held
        (scalars or (N,)): the same as :meth:`run` of them (bit-identical to steps),
        without building the series. Returns the half-sarcomere length after each
        step, nm, shape (n_steps, N); :attr:`last` is the last step's outputs."""
        dt = check.time_step_s(dt_s)
        fa = check.vector(f_act, "f_act", self.n_cells)
        check.check_fractions(fa, "f_act")
        cmd = check.vector(cmd_length_nm, "cmd_length_nm", self.n_cells)
        check.check_lengths(cmd, "cmd_length_nm")
        return self._run_held(dt, fa, cmd, n_steps)[:, :, 5].copy()  # hs_length

    def _run_held(self, dt: float, fa: np.ndarray, cmd: np.ndarray, n_steps: int
                  ) -> np.ndarray:
        """:meth:`run_held` of validated inputs (dt a float, fa and cmd float64 (N,)):
        the outputs of every step, (T, N, N_OUT) in the order of OUT_NAMES."""
        T = int(n_steps)
        if T < 1:
            raise ModelInputError(f"n_steps={n_steps!r} must be >= 1")
        res = self._impl.run_held(dt, fa, cmd, T)
        self._book_held(dt, T, res[T - 1])
        return res

    def _book_held(self, dt: float, T: int, last: np.ndarray) -> None:
        """Keep the books of T steps of dt that the backend's state has already taken:
        time, step count and :attr:`last` (built when asked for from ``last``, the last
        step's outputs (N, N_OUT) in the order of OUT_NAMES, slack as 1.0 / 0.0)."""
        t = self._time_s
        for _ in range(T):  # as run's sequential sum, and as time_s += dt each step
            t += dt
        self._time_s = t
        self._steps += T
        self._last = None
        self._last_out = last

    def _result(self, out: tuple[np.ndarray, ...], cmd: np.ndarray, fa: np.ndarray
                ) -> BatchStepResult:
        """The BatchStepResult of backend outputs (in the order of OUT_NAMES)."""
        F, Fa, Fp, fb, fo, L, slack = out
        return BatchStepResult(
            time_s=self._time_s, force=F, force_active=Fa, force_passive=Fp, f_bound=fb,
            f_overlap=fo, hs_length=L, cmd_length=cmd, f_act=fa, slack=slack)


def _step_result(time_s: float, force: float, force_active: float, force_passive: float,
                 f_bound: float, f_overlap: float, hs_length: float, cmd_length: float,
                 f_act: float) -> StepResult:
    """A StepResult of floats without the frozen-dataclass __init__ (slack: the length
    differs from the command)."""
    res = _new_object(StepResult)
    _set_attr(res, "__dict__", {
        "time_s": time_s, "force": force, "force_active": force_active,
        "force_passive": force_passive, "f_bound": f_bound, "f_overlap": f_overlap,
        "hs_length": hs_length, "cmd_length": cmd_length, "f_act": f_act,
        "slack": hs_length != cmd_length})
    return res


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
        # the hot path: hs.step is the batch's step_single itself (the method below says
        # the same), which spares a Python call per step (~0.07 us of ~1.5)
        self.step = self._batch.step_single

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
    def off_fraction(self) -> float:
        """f_off, the fraction of heads in the myosin OFF state (docs/model.md; 0 when off)."""
        return float(self._batch.off_fraction[0])

    @property
    def titin_anchor_nm(self) -> float:
        """The active-titin anchor length L_t, nm (docs/model.md)."""
        return float(self._batch.titin_anchor_nm[0])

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
        return self._batch.step_single(dt_s, f_act, cmd_length_nm)

    def run(self, dt_s: float, f_act: Any, cmd_length_nm: Any) -> dict[str, np.ndarray]:
        """T steps at once (see :meth:`HalfSarcomereBatch.run`): arrays of shape (T,)."""
        out = self._batch.run(dt_s, f_act, cmd_length_nm)
        return {key: (v if key == "t" else v[:, 0]) for key, v in out.items()}

    def run_held(self, dt_s: float, f_act: float, cmd_length_nm: float, n_steps: int
                 ) -> tuple[StepResult, np.ndarray]:
        """n_steps steps with f_act and cmd_length_nm held (bit-identical to steps): (the
        last step's result, the length after each step, nm, shape (n_steps,))."""
        dt = check.time_step_s(dt_s)
        fa = check.fraction(f_act, "f_act")
        cmd = check.length(cmd_length_nm, "cmd_length_nm")
        b = self._batch
        res = b._run_held(dt, np.array([fa]), np.array([cmd]), n_steps)
        F, Fa, Fp, fb, fo, L = res[-1, 0, :6].tolist()
        return _step_result(b.time_s, F, Fa, Fp, fb, fo, L, cmd, fa), res[:, 0, 5].copy()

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
