"""What the two implementations of the step share: tolerances, limits, array layouts.

The root search and the slack step are written twice on purpose, as numpy code
(:mod:`xbridge_ros.core.backends`, the reference) and as numba kernels
(:mod:`xbridge_ros.core.kernels`); the numbers they must agree on, and the packing
of the arrays the kernels take, are defined here once. This module imports numpy
only (never numba).

Array layouts (one row per cell, float64, C-contiguous):

* state ``S``: ``[L, L_cmd, f_act, sum(n), sum(n (x + x_ps)), cached, f_off, L_t,
  n_0 .. n_{nb-1}]`` (:data:`S_N` is where n starts). The two sums are the last step's
  outputs, which the next step needs again; ``cached`` is 1 when they are valid (0 after
  a new state is packed), and the kernels recompute them, by the same function, when
  not; ``f_off`` (the OFF fraction) and ``L_t`` (the titin anchor, nm) are the state of
  the extensions of docs/model.md, read and written only when they are on;
* constants ``C`` for one dt: ``[params (:data:`C_XV` values) | x + x_ps | exp(-g dt) |
  f/g (1 - exp(-g dt))]``, the params at the indices ``P_*`` (:func:`pack_constants`).
"""

from __future__ import annotations

import numpy as np

#: The bracketed root search stops when the bracket is narrower than this (nm).
ROOT_TOLERANCE_NM = 1e-10
#: Most iterations of the Illinois false-position loop inside one bracket.
ROOT_MAX_ITERATIONS = 200
#: The lengthening search for a zero-force length gives up this far out (nm).
ZERO_SEARCH_LIMIT_NM = 1e7
#: Smallest normal float64: populations and rate constants below it are flushed to 0
#: by the numba kernels (subnormal arithmetic is ~100 times slower on x86).
TINY = 2.2250738585072014e-308
#: ``passive_mode`` -> the code the step implementations branch on.
PASSIVE_CODES = {"off": 0, "linear": 1, "exponential": 2}

# parameter columns of a constants row (see the module docstring)
P_THIN, P_THICK, P_MAXOV, P_FALLOFF, P_K, P_C, P_MINL, P_PCODE = 0, 1, 2, 3, 4, 5, 6, 7
P_KP, P_LS, P_SIGMA, P_LSCALE, P_OFFSET, P_DX = 8, 9, 10, 11, 12, 13
P_FTOL, P_MINFB, P_DT = 14, 15, 16  # force tolerance, slack_min_bound_fraction, dt (s)
P_SHORTONLY = 17  # slack_only_when_shortened (1.0 / 0.0)
# the extensions (docs/model.md): OFF state switch (1.0 / 0.0), k_to_off, k_to_on (s^-1),
# off_k_force / off_force_ref (m^2 N^-1), the parked fraction phi, the first parking bin
# (as a float), dt * sum of f over the parking bins; titin k_active (0: off), tau_passive,
# tau_active (s)
P_OFF, P_KTOFF, P_KTON, P_KFR, P_PHI, P_IPARK, P_FPARK = 18, 19, 20, 21, 22, 23, 24
P_TKA, P_TAUP, P_TAUA = 25, 26, 27
# shortening-side parking (docs/model.md): its fraction (0: off), the number of bins with
# x <= off_park_short_x_nm (as a float), dt * sum of f over them
P_PHIS, P_NSHORT, P_FPARKS = 28, 29, 30
#: where x + x_ps starts in a constants row (then decay, then gain, nb values each)
C_XV = 32  # (a multiple of 8: the per-bin arrays start 64-byte aligned in a row)
#: where n starts in a state row; before it: L, L_cmd, f_act, sum n, sum n (x + x_ps),
#: cached, f_off, L_t
S_N = 8
S_L, S_LCMD, S_FACT, S_FB, S_D, S_OK, S_OFF, S_LT = 0, 1, 2, 3, 4, 5, 6, 7
#: output columns of the kernels, per cell and step
OUT_NAMES = ("force", "force_active", "force_passive", "f_bound", "f_overlap", "hs_length",
             "slack")
N_OUT = len(OUT_NAMES)

# status codes of the kernels
OK = 0
NONE = 1  # internal: "no root before the limit" / "the step is not slack"
NO_ROOT = 2  # a lengthening search found no zero-force length within the limit
BAD_INPUT = 3  # step_one only: activation or command out of range


def no_root_message(cell: int) -> str:
    """The error of a failed lengthening search (a passive force that never rises)."""
    return f"cell {cell}: no length within {ZERO_SEARCH_LIMIT_NM:g} nm bears zero force"


def constant_columns(cells) -> dict[int, np.ndarray]:
    """The parameter columns of a constants row, from a :class:`backends.CellConstants`."""
    return {
        P_THIN: cells.thin, P_THICK: cells.thick, P_MAXOV: cells.max_overlap,
        P_FALLOFF: cells.falloff, P_K: cells.K, P_C: cells.compliance,
        P_MINL: cells.min_length, P_PCODE: cells.passive_code, P_KP: cells.kp,
        P_LS: cells.Ls, P_SIGMA: cells.sigma, P_LSCALE: cells.lscale,
        P_OFFSET: cells.offset, P_DX: np.full(cells.n_cells, cells.dx_nm),
        P_FTOL: cells.force_tolerance, P_MINFB: cells.min_bound,
        P_SHORTONLY: cells.shortened_only.astype(np.float64),
        P_OFF: cells.off_on.astype(np.float64), P_KTOFF: cells.k_to_off,
        P_KTON: cells.k_to_on, P_KFR: cells.k_force_rel, P_PHI: cells.park_fraction,
        P_IPARK: cells.park_bin.astype(np.float64), P_TKA: cells.titin_k,
        P_TAUP: cells.titin_tau_p, P_TAUA: cells.titin_tau_a,
        P_PHIS: cells.park_short_fraction, P_NSHORT: cells.park_short_bins.astype(np.float64),
    }


def pack_constants(cells, dt: float, decay: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """The constants array C of the kernels for one dt (subnormal rates flushed to 0)."""
    nb = cells.xv.shape[1]
    C = np.zeros((cells.n_cells, C_XV + 3 * nb))
    for col, v in constant_columns(cells).items():
        C[:, col] = v
    C[:, P_DT] = dt
    C[:, P_FPARK] = dt * cells.park_attach_sum
    C[:, P_FPARKS] = dt * cells.park_short_attach_sum
    C[:, C_XV:C_XV + nb] = cells.xv
    C[:, C_XV + nb:C_XV + 2 * nb] = np.where(decay < TINY, 0.0, decay)
    C[:, C_XV + 2 * nb:] = np.where(gain < TINY, 0.0, gain)
    return C


def pack_state(n: np.ndarray, L: np.ndarray, L_cmd: np.ndarray, f_act: np.ndarray,
               f_off: np.ndarray | None = None, L_t: np.ndarray | None = None
               ) -> np.ndarray:
    """The state array S of the kernels (cached sums marked invalid); f_off defaults to
    0, the titin anchor L_t to L."""
    S = np.zeros((n.shape[0], S_N + n.shape[1]))
    S[:, S_L] = L
    S[:, S_LCMD] = L_cmd
    S[:, S_FACT] = f_act
    S[:, S_OFF] = 0.0 if f_off is None else f_off
    S[:, S_LT] = L if L_t is None else L_t
    S[:, S_N:] = n
    return S


def fingerprint() -> tuple:
    """Every number above that the compiled kernels freeze in (see kernels._frozen)."""
    return (ROOT_TOLERANCE_NM, ROOT_MAX_ITERATIONS, ZERO_SEARCH_LIMIT_NM, TINY,
            P_THIN, P_THICK, P_MAXOV, P_FALLOFF, P_K, P_C, P_MINL, P_PCODE, P_KP, P_LS,
            P_SIGMA, P_LSCALE, P_OFFSET, P_DX, P_FTOL, P_MINFB, P_DT, P_SHORTONLY, C_XV, S_N,
            S_L, S_LCMD, S_FACT, S_FB, S_D, S_OK, N_OUT, OK, NONE, NO_ROOT, BAD_INPUT,
            P_OFF, P_KTOFF, P_KTON, P_KFR, P_PHI, P_IPARK, P_FPARK, P_TKA, P_TAUP, P_TAUA,
            S_OFF, S_LT, P_PHIS, P_NSHORT, P_FPARKS)
