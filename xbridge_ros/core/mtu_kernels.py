"""One compiled call per block of held steps for N rigid-tendon MTUs with spindles (numba).

:func:`rigid_mtu_spindle_held` is what :class:`xbridge_ros.core.mtu_batch.RigidMTUBatch`
runs with the numba backend: the fibres' block (:func:`kernels.run_held_cells`), the
fibres' half-sarcomere length after each step, then the spindles' block on those
lengths (:func:`kernels.run_spindle_cells`), in one call, so one loop step of N muscles
is one kernel call. It calls the kernels themselves: the same compiled operations, the
same numbers as the two calls one after the other (tests/test_batch_hopper.py). All or
nothing: when the spindles' block fails, the fibres' state is put back.

Imported only with the numba backend. numba caches this module's compiled code on disk
keyed on this file alone, and that code has the kernels it calls compiled in; so the
digest of the sources it depends on (kernels.py, numerics.py, spindle.py) is frozen into
it too, and the cache is flushed when they changed (:func:`_flush_stale_cache`, as
kernels.py does for its shared numbers).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
from numba import njit, types

from . import kernels, numerics, spindle
from .kernels import run_held_cells, run_spindle_cells

__all__ = ["SOURCE_DIGEST", "rigid_mtu_spindle_held"]


def _source_digest() -> int:
    """A digest of the sources whose compiled code this module's kernel contains."""
    h = hashlib.sha256()
    for mod in (kernels, numerics, spindle):
        h.update(Path(mod.__file__).read_bytes())
    return int(h.hexdigest()[:15], 16)


#: the digest of kernels.py, numerics.py and spindle.py (see the module docstring)
SOURCE_DIGEST = _source_digest()


def _jit(fn):
    try:
        return njit(cache=True, fastmath=False, error_model="numpy")(fn)
    except RuntimeError:  # pragma: no cover - no cache directory writable
        return njit(cache=False, fastmath=False, error_model="numpy")(fn)


@_jit
def _frozen_digest():
    """SOURCE_DIGEST as this module's compiled code has it."""
    return SOURCE_DIGEST


@_jit
def rigid_mtu_spindle_held(S_f, C_f, fa, cmd, out_f, S_s, C_s, fa_s, L_ref, gain, a, dt,
                           F_prev, yank, k_aff, out_s, aff):
    """T = out_f.shape[0] held steps of N fibres (S_f, C_f, activations fa and commands
    cmd (N,), outputs into out_f (T, N, N_OUT)), then the N spindles (S_s, C_s, fa_s
    (2N,), ..., as kernels.run_spindle_cells) stretched with the fibres' lengths of each
    step (out_s (T, 2N, N_OUT), afferents into aff (5, N)).

    Returns -1 (both done, in place); i >= 0: fibre i failed (nothing changed); -2: a
    spindle length the validating path refuses, or -3 - j: spindle fibre j failed (the
    fibres' state put back, nothing changed).
    """
    T = out_f.shape[0]
    N = S_f.shape[0]
    backup = S_f.copy()
    st = run_held_cells(S_f, C_f, fa, cmd, out_f)
    if st >= 0:
        return st
    L = np.empty((T, N))
    for k in range(T):
        for i in range(N):
            L[k, i] = out_f[k, i, 5]
    st = run_spindle_cells(S_s, C_s, fa_s, L, L_ref, gain, a, dt, F_prev, yank, k_aff,
                           out_s, aff)
    if st == -1:
        return -1
    S_f[:, :] = backup
    if st == -2:
        return -2
    return -3 - st


def _flush_stale_cache() -> bool:
    """Flush this module's on-disk cache when it was compiled against other sources of
    the kernels it calls (True when it was)."""
    if _frozen_digest() == SOURCE_DIGEST:
        return False
    for obj in (_frozen_digest, rigid_mtu_spindle_held):
        cache = getattr(obj, "_cache", None)
        if cache is not None and hasattr(cache, "flush"):
            cache.flush()
    return True


CACHE_WAS_STALE = _flush_stale_cache()

#: The argument types RigidMTUBatch passes (C-contiguous float64 arrays, dt a float):
#: compiled (or loaded from the cache) on import, so scripts/setup.sh can compile it once.
_A1, _A2, _A3 = types.float64[::1], types.float64[:, ::1], types.float64[:, :, ::1]
HELD_SIGNATURE = types.int64(_A2, _A2, _A1, _A1, _A3, _A2, _A2, _A1, _A1, _A1, _A1,
                             types.float64, _A1, _A1, _A2, _A3, _A2)
rigid_mtu_spindle_held.compile(HELD_SIGNATURE)
