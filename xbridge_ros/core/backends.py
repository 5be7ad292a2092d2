"""The two implementations of the half-sarcomere step behind one small interface.

:class:`~xbridge_ros.core.model.HalfSarcomereBatch` validates its inputs and keeps
the books (time, step count, the last outputs) once, in its public ``step`` and
``run``; it hands the validated arrays to one backend, chosen at construction
(:func:`make_backend`):

* :class:`NumpyBackend`: the reference, numpy code written for clarity (one step
  of all cells vectorised; the slack form, when a cell needs it, per cell);
* :class:`NumbaBackend`: the compiled kernels of :mod:`xbridge_ros.core.kernels`,
  the same algorithm operation for operation, with the state packed in one array.

A backend holds the state (``n``, ``L``, ``L_cmd``, ``f_act``: read them, install a
new one with :meth:`load`) and implements

* ``step(dt, f_act, cmd) -> tuple`` of (N,) arrays in the order of
  :data:`~xbridge_ros.core.numerics.OUT_NAMES` (slack as bool);
* ``run(dt, f_act, cmd) -> dict`` of (T, N) arrays, exactly the same steps;
* ``run_held(dt, f_act, cmd, T) -> array`` (T, N, N_OUT): ``run`` with (N,) inputs held;
* ``step_one(dt_s, f_act, cmd) -> tuple``: the unvalidated single-cell fast path,
  the numba kernel's output tuple (status first; status 0: the state has moved on,
  anything else: nothing changed, take the validated path), available for a dt once
  ``prepare_step_one(dt)`` has run after a validated step with it; numpy: never.

Both leave their state untouched when they raise. The per-cell constants and the
numpy physics the batch's public methods use (overlap, passive force, the
kinetics over one dt) are :class:`CellConstants`, shared by both backends.
Units: lengths nm, time s, force as stress N m^-2, rates s^-1.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .numerics import (
    OUT_NAMES,
    PASSIVE_CODES,
    ROOT_MAX_ITERATIONS,
    ROOT_TOLERANCE_NM,
    S_FACT,
    S_L,
    S_LCMD,
    S_LT,
    S_N,
    S_OFF,
    ZERO_SEARCH_LIMIT_NM,
    no_root_message,
    pack_constants,
    pack_state,
)
from .params import HalfSarcomereParams
from .rates import rates_per_s, strain_grid_nm
from .validation import ModelInputError

__all__ = ["BACKEND_CLASSES", "CellConstants", "NumbaBackend", "NumpyBackend", "make_backend"]

_CACHE_SIZE = 16  # dt values whose constants are kept
#: what step_one returns when it did not step (status -1)
NOT_STEPPED = (-1,)


class CellConstants:
    """The constants of N cells on one strain grid, and the numpy physics on them.

    Arrays of shape (N,) per parameter (units as in :class:`HalfSarcomereParams`),
    ``f`` and ``g`` (N, n_bins) rates (s^-1), ``xv`` (N, n_bins) moment arms x + x_ps (nm).
    """

    def __init__(self, params: Sequence[HalfSarcomereParams]) -> None:
        ps = tuple(params)
        self.n_cells = len(ps)
        self.x_nm = strain_grid_nm(ps[0])
        self.dx_nm = ps[0].dx_nm
        arr = lambda name: np.array([getattr(p, name) for p in ps], dtype=np.float64)  # noqa: E731
        self.thin = arr("thin_filament_nm")
        self.thick = arr("thick_filament_nm")
        self.max_overlap = self.thick - arr("bare_zone_nm")
        self.falloff = arr("overlap_falloff_per_nm")
        self.K = np.array([p.force_per_nm_N_per_m2 for p in ps])
        self.xps = arr("x_ps_nm")
        self.compliance = arr("compliance_factor")
        self.min_length = arr("min_length_nm")
        self.passive_code = np.array([PASSIVE_CODES[p.passive_mode] for p in ps])
        self.kp = arr("k_passive_N_per_m2_per_nm")
        self.Ls = arr("passive_slack_length_nm")
        self.sigma = arr("passive_sigma_N_per_m2")
        self.lscale = arr("passive_length_scale_nm")
        self.offset = arr("passive_offset_N_per_m2")
        self.force_tolerance = arr("force_tolerance_N_per_m2")
        self.min_bound = arr("slack_min_bound_fraction")
        self.shortened_only = np.array([p.slack_only_when_shortened for p in ps])
        rates = [rates_per_s(p) for p in ps]
        self.f = np.array([r[0] for r in rates])
        self.g = np.array([r[1] for r in rates])
        # moment arm of each bin for the force sum: x + x_ps, nm
        self.xv = self.x_nm[None, :] + self.xps[:, None]
        self.any_passive = bool(np.any(self.passive_code != 0))
        # the extensions of docs/model.md (per cell; the any_* flags skip them entirely)
        self.off_on = np.array([p.off_state for p in ps])
        self.any_off = bool(np.any(self.off_on))
        on = self.off_on.astype(np.float64)
        self.k_to_off = on * arr("k_to_off_per_s")
        self.k_to_on = on * arr("k_to_on_per_s")
        self.k_force_rel = on * arr("off_k_force") / arr("off_force_ref_N_per_m2")
        self.park_fraction = on * arr("off_park_fraction")
        self.initial_off = on * arr("initial_off_fraction")
        # the first bin with x >= off_park_x_nm (nb when none), and sum f over x >= it
        self.park_bin = np.array([int(np.searchsorted(self.x_nm, p.off_park_x_nm - 1e-9))
                                  for p in ps])
        self.park_mask = (np.arange(self.x_nm.size)[None, :] >= self.park_bin[:, None]
                          ).astype(np.float64)
        self.titin_k = arr("titin_k_active_N_per_m2_per_nm")
        self.any_titin = bool(np.any(self.titin_k > 0))
        self.titin_tau_p = arr("titin_tau_passive_s")
        self.titin_tau_a = arr("titin_tau_active_s")
        self.park_attach_sum = _rowdot(self.f, self.park_mask)  # sum f over the parking bins
        # shortening-side parking: bins with x <= off_park_short_x_nm (0 bins where off)
        self.park_short_fraction = on * arr("off_park_short_fraction")
        self.park_short_bins = np.array([int(np.searchsorted(self.x_nm, p.off_park_short_x_nm
                                                             + 1e-9, side="right"))
                                         for p in ps])
        self.park_short_mask = (np.arange(self.x_nm.size)[None, :]
                                < self.park_short_bins[:, None]).astype(np.float64)
        self.park_short_attach_sum = _rowdot(self.f, self.park_short_mask)
        self.any_park_short = bool(np.any(self.park_short_fraction > 0))
        self._kinetics_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def overlap(self, length_nm: np.ndarray | float) -> np.ndarray:
        """Filament overlap fraction f_overlap at half-sarcomere length(s), nm."""
        L = np.broadcast_to(np.asarray(length_nm, dtype=np.float64), (self.n_cells,))
        long = np.clip((self.thin + self.thick - L) / self.max_overlap, 0.0, 1.0)
        short = np.maximum(0.0, 1.0 + self.falloff * (L - self.thin))
        return np.where(L >= self.thin, long, short)

    def passive_force(self, length_nm: np.ndarray | float) -> np.ndarray:
        """Passive force at length(s), including the constant offset, N m^-2."""
        L = np.broadcast_to(np.asarray(length_nm, dtype=np.float64), (self.n_cells,))
        if not self.any_passive:
            return self.offset.copy()
        # no passive force below the slack length (the thesis: passive force only at or
        # above that length; a spring that pushes would make a short half-sarcomere slack)
        d = np.maximum(L - self.Ls, 0.0)
        lin = self.kp * d
        expo = self.sigma * np.expm1(d / self.lscale)
        return self.offset + np.where(self.passive_code == 1, lin,
                                      np.where(self.passive_code == 2, expo, 0.0))

    def passive_slope(self, L: np.ndarray) -> np.ndarray:
        """d(passive)/dL at L, N m^-2 nm^-1 (lower-bounds the passive change on shortening)."""
        if not self.any_passive:
            return np.zeros(self.n_cells)
        expo = self.sigma / self.lscale * np.exp((L - self.Ls) / self.lscale)
        slope = np.where(self.passive_code == 1, self.kp,
                         np.where(self.passive_code == 2, expo, 0.0))
        return np.where(L > self.Ls, slope, 0.0)

    def titin_force(self, L: np.ndarray, tk: np.ndarray, L_t: np.ndarray) -> np.ndarray:
        """Active titin stress tk max(0, L - L_t), N m^-2 (tk = f_act k_active)."""
        return tk * np.maximum(L - L_t, 0.0)

    def titin_anchor(self, dt: float, fa: np.ndarray, L: np.ndarray, L_t: np.ndarray
                     ) -> np.ndarray:
        """The titin anchor after dt with the length held at L (exact): L + (L_t - L)
        exp(-dt / tau), tau = tau_passive + f_act (tau_active - tau_passive)."""
        tau = self.titin_tau_p + fa * (self.titin_tau_a - self.titin_tau_p)
        return L + (L_t - L) * np.exp(-dt / tau)

    def off_update(self, dt: float, f_off: np.ndarray, fb0: np.ndarray, F0: np.ndarray,
                   n0: np.ndarray, n1: np.ndarray, A: np.ndarray) -> np.ndarray:
        """The OFF fraction after the kinetics n0 -> n1 of one step (docs/model.md), not
        yet capped: the exact solution of df/dt = k_off (1 - fb0 - f) - k_on' f with fb0
        and the force F0 held, plus phi times the heads detached from the parking bins,
        sum (n0 - n1) + A dt sum f over them (exact for the step's kinetics)."""
        b = self.k_to_off + self.k_to_on * (1.0 + self.k_force_rel * np.maximum(F0, 0.0))
        safe = np.where(b > 0, b, 1.0)
        f_inf = np.where(b > 0, self.k_to_off * (1.0 - fb0) / safe, f_off)
        relaxed = f_inf + (f_off - f_inf) * np.exp(-b * dt)
        parked = _rowdot(n0 - n1, self.park_mask) + A * (dt * self.park_attach_sum)
        out = relaxed + self.park_fraction * parked
        if self.any_park_short:  # shortening-side parking, a switch off by default
            short = _rowdot(n0 - n1, self.park_short_mask) + A * (dt * self.park_short_attach_sum)
            out = out + self.park_short_fraction * short
        return out

    def kinetics(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(exp(-g dt), f/g (1 - exp(-g dt))) for a validated dt (s), cached; a dt too
        long for the rates raises :class:`ModelInputError`."""
        cached = self._kinetics_cache.get(dt)
        if cached is None:
            decay = np.exp(-self.g * dt)
            gain = self.f / self.g * (-np.expm1(-self.g * dt))
            total_gain = gain.sum(axis=1)
            if np.any(total_gain > 1.0):
                worst = float(total_gain.max())
                raise ModelInputError(
                    f"dt={dt!r} s is too long for these rates: attachment over one step "
                    f"would overfill the available sites (gain {worst:.3g} > 1); use a "
                    f"shorter dt")
            if len(self._kinetics_cache) > _CACHE_SIZE:
                self._kinetics_cache.clear()
            cached = self._kinetics_cache[dt] = (decay, gain)
        return cached

    def outputs(self, n: np.ndarray, L: np.ndarray, L_cmd: np.ndarray
                ) -> tuple[np.ndarray, ...]:
        """The step outputs (in the order of :data:`OUT_NAMES`) of distributions n at
        lengths L (nm) commanded to L_cmd."""
        active = self.K * _rowdot(n, self.xv)
        passive = self.passive_force(L)
        return (active + passive, active, passive, n.sum(axis=1), self.overlap(L), L.copy(),
                L != L_cmd)

    def force_if_moved(self, n: np.ndarray, L: np.ndarray, L_new: np.ndarray) -> np.ndarray:
        """Total force (N m^-2) of distributions n moved from L to L_new (nm), no kinetics."""
        p = self.compliance * (L_new - L) / self.dx_nm
        return self.K * _rowdot(_shift_rows(n, p), self.xv) + self.passive_force(L_new)

    def unloaded(self, f_bound: np.ndarray, L_max: np.ndarray) -> np.ndarray:
        """Cells that bear no force at any length up to L_max (nm): MODEL_SPEC "Nothing bound".

        f_bound below slack_min_bound_fraction and no passive force at L_max
        (passive force never falls with length, so none at any shorter length).
        """
        return (f_bound < self.min_bound) & (self.passive_force(L_max) == 0.0)


# -------------------------------------------------------------------- numpy
class NumpyBackend:
    """The reference step, in numpy (MODEL_SPEC's order of one step, slack per cell)."""

    name = "numpy"

    def __init__(self, cells: CellConstants) -> None:
        self.cells = cells

    def load(self, n: np.ndarray, L: np.ndarray, L_cmd: np.ndarray, f_act: np.ndarray,
             f_off: np.ndarray | None = None, L_t: np.ndarray | None = None) -> None:
        """Install a state (copied); f_off defaults to 0, the titin anchor L_t to L."""
        self.n = np.array(n, dtype=np.float64)
        self.L = np.array(L, dtype=np.float64)
        self.L_cmd = np.array(L_cmd, dtype=np.float64)
        self.f_act = np.array(f_act, dtype=np.float64)
        self.f_off = np.zeros(self.L.shape) if f_off is None else np.array(f_off, np.float64)
        self.L_t = self.L.copy() if L_t is None else np.array(L_t, dtype=np.float64)

    def prepare_step_one(self, dt: float) -> None:
        """No fast path here: every single-cell step takes the validated path."""

    def step_one(self, dt_s: Any, f_act: Any, cmd_length_nm: Any) -> tuple:
        return NOT_STEPPED

    def step(self, dt: float, fa: np.ndarray, cmd: np.ndarray) -> tuple[np.ndarray, ...]:
        cl = self.cells
        if cl.any_off or cl.any_titin:
            return self._step_ext(dt, fa, cmd)
        decay, gain = cl.kinetics(dt)

        n, L = self.n, self.L
        target = np.maximum(cmd, cl.min_length)
        ds = target - L
        fb0 = n.sum(axis=1)
        F0 = cl.K * _rowdot(n, cl.xv) + cl.passive_force(L)
        # F(s) >= F0 + s (K c f_bound + passive slope) for s < 0: where that
        # lower bound stays positive at the command, no root lies before it.
        # |F0| <= force tolerance counts as zero force (MODEL_SPEC "Slack").
        bound = F0 + ds * (cl.K * cl.compliance * fb0 + cl.passive_slope(L))
        tol = cl.force_tolerance
        # negative force makes a step slack only if it shortens, unless the onset rule
        # is off (MODEL_SPEC "Slack", as the thesis: slack when shortened too quickly)
        maybe = (((F0 < -tol) & ((ds < 0) | ~cl.shortened_only))
                 | ((ds < 0) & ((np.abs(F0) <= tol) | (bound <= 0))))
        if np.any(maybe):
            # nothing bound and no passive force over the step's lengths (passive force
            # never falls with length): unloaded, the step is ordinary length control
            maybe &= ~cl.unloaded(fb0, np.maximum(L, target))

        # ordinary length-control step for every cell
        fo = cl.overlap(target)
        A = np.maximum(0.0, np.minimum(fa, fa * fo) - fb0)
        n_new = n * decay + gain * A[:, None]
        if np.any(ds != 0):
            n_new = _shift_rows(n_new, cl.compliance * ds / cl.dx_nm)
        L_new = target.copy()

        for i in np.flatnonzero(maybe):
            res = self._slack_step(i, n[i], L[i], F0[i], target[i], fa[i],
                                   decay[i], gain[i])
            if res is not None:
                n_new[i], L_new[i] = res[:2]

        self.n = n_new
        self.L = L_new
        self.L_cmd = cmd.copy()
        self.f_act = fa.copy()
        return cl.outputs(n_new, L_new, cmd)

    def _step_ext(self, dt: float, fa: np.ndarray, cmd: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`step` with the extensions of docs/model.md (the OFF state, active titin)
        on in some cell: the same order, plus the OFF availability factor, the OFF update
        after the kinetics (before the shift), the titin force in every total force and
        the anchor update at the step's new length."""
        cl = self.cells
        decay, gain = cl.kinetics(dt)

        n, L, f_off, L_t = self.n, self.L, self.f_off, self.L_t
        tk = fa * cl.titin_k  # titin stiffness of this step (0 where off)
        target = np.maximum(cmd, cl.min_length)
        ds = target - L
        fb0 = n.sum(axis=1)
        F0 = cl.K * _rowdot(n, cl.xv) + cl.passive_force(L) + cl.titin_force(L, tk, L_t)
        slope = cl.passive_slope(L) + np.where(L > L_t, tk, 0.0)
        bound = F0 + ds * (cl.K * cl.compliance * fb0 + slope)
        tol = cl.force_tolerance
        maybe = (((F0 < -tol) & ((ds < 0) | ~cl.shortened_only))
                 | ((ds < 0) & ((np.abs(F0) <= tol) | (bound <= 0))))
        if np.any(maybe):
            L_max = np.maximum(L, target)
            maybe &= ~(cl.unloaded(fb0, L_max) & (cl.titin_force(L_max, tk, L_t) == 0.0))

        fo = cl.overlap(target)
        A = np.maximum(0.0, np.minimum(fa, fa * fo) * (1.0 - f_off) - fb0)
        n_kin = n * decay + gain * A[:, None]
        off_new = cl.off_update(dt, f_off, fb0, F0, n, n_kin, A) if cl.any_off else f_off
        n_new = _shift_rows(n_kin, cl.compliance * ds / cl.dx_nm) if np.any(ds != 0) \
            else n_kin
        L_new = target.copy()

        for i in np.flatnonzero(maybe):
            res = self._slack_step(i, n[i], L[i], F0[i], target[i], fa[i], decay[i], gain[i],
                                   f_off[i], tk[i], L_t[i])
            if res is not None:
                n_new[i], L_new[i], (n1, n2, A1) = res
                if cl.any_off:
                    sl = slice(i, i + 1)
                    off_new[i] = cl.off_update(dt, f_off[sl], n1.sum()[None], F0[sl],
                                               n1[None], n2[None], np.array([A1]))[0] \
                        if cl.off_on[i] else f_off[i]

        fb_new = n_new.sum(axis=1)
        if cl.any_off:  # the ON pool 1 - f_bound - f_off stays >= 0 (docs/model.md)
            off_new = np.where(cl.off_on, np.clip(np.minimum(off_new, 1.0 - fb_new), 0.0, 1.0),
                               f_off)
        Lt_new = cl.titin_anchor(dt, fa, L_new, L_t) if cl.any_titin else L_t
        self.n = n_new
        self.L = L_new
        self.L_cmd = cmd.copy()
        self.f_act = fa.copy()
        self.f_off = off_new
        self.L_t = Lt_new
        F, Fa, Fp, fb, fo_out, L_out, slack = cl.outputs(n_new, L_new, cmd)
        if cl.any_titin:
            Ft = cl.titin_force(L_new, tk, Lt_new)
            F, Fp = F + Ft, Fp + Ft
        return F, Fa, Fp, fb, fo_out, L_out, slack

    def run(self, dt: float, fa: np.ndarray, cmd: np.ndarray) -> dict[str, np.ndarray]:
        T, N = fa.shape
        out = {key: np.empty((T, N), dtype=bool if key == "slack" else np.float64)
               for key in OUT_NAMES}
        saved = (self.n, self.L, self.L_cmd, self.f_act, self.f_off, self.L_t)
        try:
            for k in range(T):
                r = self.step(dt, fa[k], cmd[k])
                for j, key in enumerate(OUT_NAMES):
                    out[key][k] = r[j]
        except BaseException:
            self.n, self.L, self.L_cmd, self.f_act, self.f_off, self.L_t = saved
            raise
        return out

    def run_held(self, dt: float, fa: np.ndarray, cmd: np.ndarray, T: int) -> np.ndarray:
        """T steps with fa, cmd (N,) held (:meth:`run` of them): outputs (T, N, N_OUT) in
        the order of OUT_NAMES, slack as 1.0 / 0.0."""
        N = fa.shape[0]
        out = self.run(dt, np.broadcast_to(fa, (T, N)), np.broadcast_to(cmd, (T, N)))
        return np.stack([out[key].astype(np.float64) for key in OUT_NAMES], axis=2)

    # ------------------------------------------------------------------ slack
    def _cell_force(self, i: int, n_row: np.ndarray, L: float, s: float, tk: float = 0.0,
                    L_t: float = 0.0) -> float:
        """Total force of cell i's distribution n_row, at length L, moved by s nm (with
        active titin of stiffness tk anchored at L_t when tk > 0)."""
        cl = self.cells
        p = cl.compliance[i] * s / cl.dx_nm
        shifted = _shift_row(n_row, p) if s != 0.0 else n_row
        active = cl.K[i] * float(np.dot(shifted, cl.xv[i]))
        if tk > 0.0:
            return active + float(cl.passive_force(L + s)[i]) + tk * max(L + s - L_t, 0.0)
        return active + float(cl.passive_force(L + s)[i])

    def _find_zero(self, i: int, n_row: np.ndarray, L: float, F_now: float,
                   s_limit: float, tk: float = 0.0, L_t: float = 0.0) -> float | None:
        """The length change s (nm) at which cell i's force first reaches zero.

        Searches away from s = 0: towards shortening when F_now > 0, returning
        None if the force stays positive down to ``s_limit`` (<= 0); towards
        lengthening when F_now < 0, up to ZERO_SEARCH_LIMIT_NM. |F| within the
        force tolerance counts as zero. The bracket is built by stepping over the
        breakpoints of the piecewise-linear F(s) (every shift of one bin), so the
        root found is the sign change nearest s = 0, never the false zero that
        appears once all heads have left the grid. Inside the bracket an Illinois
        false-position iteration narrows it to ROOT_TOLERANCE_NM and the end with
        force >= 0 is returned.
        """
        cl = self.cells
        tol = cl.force_tolerance[i]
        if abs(F_now) <= tol:  # zero within the force tolerance
            return 0.0
        h = cl.dx_nm / cl.compliance[i]
        f = lambda s: self._cell_force(i, n_row, L, s, tk, L_t)  # noqa: E731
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
        exhausted = (cl.x_nm.size + 1) * h
        s, step = h, h
        while s < ZERO_SEARCH_LIMIT_NM:
            Fs = f(s)
            if Fs >= 0:
                return _illinois(f, prev_s, prev_F, s, Fs, tol)
            prev_s, prev_F = s, Fs
            if s >= exhausted:
                step *= 2.0
            s += step
        raise ModelInputError(no_root_message(i))  # pragma: no cover - a passive force
        # that never rises

    def _slack_step(self, i: int, n_row: np.ndarray, L: float, F0: float, target: float,
                    fa: float, decay: np.ndarray, gain: np.ndarray, f_off: float = 0.0,
                    tk: float = 0.0, L_t: float = 0.0) -> tuple | None:
        """The slack form of a step for cell i, or None if the step is ordinary:
        (new distribution, new length, (n before and after the kinetics, A of them))."""
        cl = self.cells
        ds = target - L
        tol = cl.force_tolerance[i]
        if F0 > tol:
            s0 = self._find_zero(i, n_row, L, F0, ds, tk, L_t)
            if s0 is None:
                return None
        elif F0 >= -tol:  # zero force within the tolerance
            if ds >= 0:
                return None
            s0 = 0.0
        else:
            if ds >= 0 and cl.shortened_only[i]:  # held or lengthened: not slack
                return None
            s0 = self._find_zero(i, n_row, L, F0, -math.inf, tk, L_t)
            if L + s0 <= target:
                return None
        L1 = L + s0
        c = cl.compliance[i]
        n1 = _shift_row(n_row, c * s0 / cl.dx_nm) if s0 != 0.0 else n_row
        fo1 = float(cl.overlap(L1)[i])
        if cl.off_on[i]:
            A1 = max(0.0, min(fa, fa * fo1) * (1.0 - f_off) - float(n1.sum()))
        else:
            A1 = max(0.0, min(fa, fa * fo1) - float(n1.sum()))
        n2 = n1 * decay + gain * A1
        F1 = self._cell_force(i, n2, L1, 0.0, tk, L_t)
        s1 = self._find_zero(i, n2, L1, F1, target - L1, tk, L_t)
        L_new = target if s1 is None else max(L1 + s1, target)
        n3 = _shift_row(n2, c * (L_new - L1) / cl.dx_nm) if L_new != L1 else n2
        return n3, L_new, (n1, n2, A1)


# -------------------------------------------------------------------- numba
class NumbaBackend:
    """The compiled kernels (:mod:`xbridge_ros.core.kernels`), state packed in one array S."""

    name = "numba"

    def __init__(self, cells: CellConstants) -> None:
        from . import kernels  # imports numba (first time: compile or load the cache)

        self.cells = cells
        self._kern = kernels
        self._kernel_step_one = kernels.step_one
        self._C_cache: dict[float, np.ndarray] = {}
        self._fast: dict[float, np.ndarray] = {}  # dt -> C, the dts step_one takes
        self.S = np.zeros((0, 0))  # the packed state (numerics), set by load

    # the state: views into S
    @property
    def n(self) -> np.ndarray:
        return self.S[:, S_N:]

    @property
    def L(self) -> np.ndarray:
        return self.S[:, S_L]

    @property
    def L_cmd(self) -> np.ndarray:
        return self.S[:, S_LCMD]

    @property
    def f_act(self) -> np.ndarray:
        return self.S[:, S_FACT]

    @property
    def f_off(self) -> np.ndarray:
        return self.S[:, S_OFF]

    @property
    def L_t(self) -> np.ndarray:
        return self.S[:, S_LT]

    def load(self, n: np.ndarray, L: np.ndarray, L_cmd: np.ndarray, f_act: np.ndarray,
             f_off: np.ndarray | None = None, L_t: np.ndarray | None = None) -> None:
        """Install a state (packed into a new S; the cached sums are recomputed); f_off
        defaults to 0, the titin anchor L_t to L."""
        self.S = pack_state(n, L, L_cmd, f_act, f_off, L_t)

    def constants(self, dt: float) -> np.ndarray:
        """The kernels' constants array for a validated dt (cached)."""
        C = self._C_cache.get(dt)
        if C is None:
            decay, gain = self.cells.kinetics(dt)
            C = pack_constants(self.cells, dt, decay, gain)
            if len(self._C_cache) > _CACHE_SIZE:
                self._C_cache.clear()
            self._C_cache[dt] = C
        return C

    def prepare_step_one(self, dt: float) -> None:
        """Make :meth:`step_one` take this (validated) dt (one-cell batches only)."""
        if self.cells.n_cells == 1 and dt not in self._fast:
            if len(self._fast) > _CACHE_SIZE:
                self._fast.clear()
            self._fast[dt] = self.constants(dt)

    def step_one(self, dt_s: Any, f_act: Any, cmd_length_nm: Any) -> tuple:
        """One call of :func:`kernels.step_one`, in place in S: (status, force,
        force_active, force_passive, f_bound, f_overlap, hs_length, f_act, cmd_length,
        dt_s). A dt not prepared, or types the compiled signature does not take, give
        :data:`NOT_STEPPED`; a status other than 0 leaves the state unchanged too."""
        try:
            C = self._fast[dt_s]
        except (KeyError, TypeError):  # not prepared, or unhashable
            return NOT_STEPPED
        try:
            return self._kernel_step_one(self.S, C, f_act, cmd_length_nm)
        except TypeError:
            return NOT_STEPPED

    def step(self, dt: float, fa: np.ndarray, cmd: np.ndarray) -> tuple[np.ndarray, ...]:
        kern = self._kern
        C = self.constants(dt)
        S_out = np.empty_like(self.S)
        res = np.empty((self.cells.n_cells, kern.N_OUT))
        bad = kern.step_cells(self.S, C, fa, cmd, S_out, res)
        if bad >= 0:
            raise ModelInputError(no_root_message(bad))
        self.S = S_out
        o = res.T.copy()
        return o[0], o[1], o[2], o[3], o[4], o[5], o[6] != 0  # OUT_NAMES

    def run(self, dt: float, fa: np.ndarray, cmd: np.ndarray) -> dict[str, np.ndarray]:
        kern = self._kern
        T, N = fa.shape
        C = self.constants(dt)
        S = self.S.copy()
        res = np.empty((T, N, kern.N_OUT))
        status = kern.run_cells(S, C, fa, cmd, res)
        if status >= 0:
            raise ModelInputError(no_root_message(status // T))
        self.S = S
        return {key: res[:, :, j] != 0 if key == "slack" else res[:, :, j].copy()
                for j, key in enumerate(OUT_NAMES)}

    def run_held(self, dt: float, fa: np.ndarray, cmd: np.ndarray, T: int) -> np.ndarray:
        """T steps with fa, cmd (N,) held (one :func:`kernels.run_held_cells` call):
        outputs (T, N, N_OUT) in the order of OUT_NAMES, slack as 1.0 / 0.0."""
        kern = self._kern
        res = np.empty((T, self.cells.n_cells, kern.N_OUT))
        bad = kern.run_held_cells(self.S, self.constants(dt), fa, cmd, res)
        if bad >= 0:
            raise ModelInputError(no_root_message(bad))
        return res


#: backend name -> class
BACKEND_CLASSES: dict[str, Callable[[CellConstants], Any]] = {
    "numpy": NumpyBackend, "numba": NumbaBackend}


def make_backend(name: str, cells: CellConstants) -> NumpyBackend | NumbaBackend:
    """The backend of a resolved name (``"numpy"`` or ``"numba"``) for these cells."""
    return BACKEND_CLASSES[name](cells)


# ----------------------------------------------------------------- numerics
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
    for _ in range(ROOT_MAX_ITERATIONS):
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
