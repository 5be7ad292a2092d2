"""Steady-state force-velocity of the model by long constant-velocity ramps (ROS-free).

Each velocity is a cell of one :class:`~xbridge_ros.core.model.HalfSarcomereBatch`:
isometric at an activation, then a ramp at that velocity, long enough that the bound
distribution is steady, whose command reaches the read length on the last step; the
force of that step over the isometric force of a reference cell is the point of the
curve (never a force read 25 ms into a 50 ms ramp, a transient of bridge elasticity;
MODEL_SPEC "Rates"). :func:`steady_state_vmax_L0_per_s` is where it falls to zero.

The thesis's force-velocity analysis (:mod:`xbridge_ros.experiments.thesis`) reports that
speed, the fits' ``force_velocity`` targets (:class:`~xbridge_ros.fitting.targets.
ForceVelocityTarget`) run the same ramps, and :mod:`xbridge_ros.fitting.curves` (which
re-exports these names) reports a fitted preset's curve with them. Velocities in L0/s,
+ = shortening; lengths nm; forces N m^-2.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.model import HalfSarcomereBatch, ModelInputError
from ..core.params import HalfSarcomereParams
from ..core.rates import rates_per_s


def ramp_durations_s(velocities_L0_per_s: np.ndarray, L0_nm: float, ramp_nm: float,
                     max_ramp_s: float, min_ramp_s: float) -> np.ndarray:
    """Duration of each velocity's ramp, s: ``ramp_nm`` / |v|, within min..max_ramp_s
    (``max_ramp_s`` for v = 0)."""
    v = np.abs(velocities_L0_per_s) * L0_nm
    with np.errstate(divide="ignore"):
        t = np.where(v > 0, ramp_nm / np.where(v > 0, v, 1.0), max_ramp_s)
    return np.clip(t, min_ramp_s, max_ramp_s)


def steady_ramp_inputs(velocities_L0_per_s: np.ndarray, dt_s: float, L0_nm: float,
                       f_act: float, settle_s: float, ramp_nm: float, max_ramp_s: float,
                       min_ramp_s: float, read_length_nm: float = 0.0,
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The inputs (activation, command length nm), each (T, n + 1), of n ramp cells and
    the isometric reference cell last: ``settle_s`` isometric, then each ramp (its
    :func:`ramp_durations_s`, in whole steps of ``dt_s``) so that the command reaches
    ``read_length_nm`` (0: ``L0_nm``) on the last step, holding its start before. The
    caller checks that no command is <= 0 nm (row 0 is the start lengths)."""
    L0 = L0_nm
    Lr = read_length_nm or L0
    ramps = np.maximum(1, np.round(ramp_durations_s(
        velocities_L0_per_s, L0, ramp_nm, max_ramp_s, min_ramp_s) / dt_s).astype(int))
    n_settle = max(1, int(round(settle_s / dt_s)))
    T = n_settle + int(ramps.max())
    vel = np.append(velocities_L0_per_s * L0, 0.0)  # nm/s, + = shortening; last: reference
    ramps = np.append(ramps, 1)
    cmd = np.empty((T, vel.size))
    k = np.arange(T)[:, None]
    # the command reaches Lr on the last step; before the ramp it holds the start
    steps_to_end = (T - 1) - k  # 0 on the last step
    start = Lr + vel * ramps * dt_s
    cmd[:] = np.where(steps_to_end >= ramps, start, Lr + vel * steps_to_end * dt_s)
    fa = np.full((T, vel.size), f_act)
    return fa, cmd


def steady_ramp_seconds(params: HalfSarcomereParams) -> float:
    """Longest ramp a steady-state point needs: 8 / (slowest detachment rate), 0.05..5 s."""
    _, g = rates_per_s(params)
    return float(np.clip(8.0 / float(np.min(g)), 0.05, 5.0))


def steady_force_velocity(params: HalfSarcomereParams, velocities_L0_per_s: Any,
                          dt_s: float | None = None, f_act: float = 1.0,
                          ramp_nm: float = 100.0, max_ramp_s: float | None = None,
                          settle_s: float | None = None,
                          backend: str = "auto") -> dict[str, np.ndarray]:
    """Steady-state force (bridges + passive) over isometric force, by long ramps.

    Each velocity (L0/s, + = shortening) is a cell of one batch: isometric at ``f_act``,
    then a ramp at that velocity whose command reaches L0 on the last step; the ramp
    lasts ``ramp_nm`` / v, at most ``max_ramp_s`` (default :func:`steady_ramp_seconds`)
    and at least 10 ms. ``dt_s`` defaults to ``params.recommended_dt_s`` or 1 ms.
    Returns ``velocity_L0_per_s``, ``force_over_isometric``, ``force_iso_N_per_m2``.
    """
    v = np.asarray(velocities_L0_per_s, dtype=float)
    dt = dt_s or params.recommended_dt_s or 1e-3
    max_ramp = max_ramp_s or steady_ramp_seconds(params)
    settle = settle_s if settle_s is not None else max(0.1, min(1.0, max_ramp))
    fa, cmd = steady_ramp_inputs(v, dt, params.optimal_length_nm, f_act, settle, ramp_nm,
                                 max_ramp, 0.01)
    if np.any(cmd <= 0):
        raise ModelInputError(f"ramp_nm={ramp_nm!r}: a ramp would need a length <= 0 nm; "
                              "shorten ramp_nm or max_ramp_s")
    n_cells = int(fa.shape[1])
    batch = HalfSarcomereBatch(params, n_cells=n_cells, initial_length_nm=cmd[0].copy(),
                               backend=backend)
    force = np.empty(n_cells)
    T = int(fa.shape[0])
    for k in range(0, T, 2000):
        out = batch.run(dt, fa[k:k + 2000], cmd[k:k + 2000])
        force = out["force"][-1]
    return {"velocity_L0_per_s": v, "force_over_isometric": force[:-1] / force[-1],
            "force_iso_N_per_m2": float(force[-1])}


#: A steady force below this fraction of isometric counts as zero (slack, rounding).
ZERO_FORCE_FRACTION = 1e-6


def _first_zero(v: np.ndarray, F: np.ndarray) -> tuple[float, float] | None:
    """The interval of the first fall of F from above to at most ZERO_FORCE_FRACTION."""
    for j in range(1, v.size):
        if F[j - 1] > ZERO_FORCE_FRACTION >= F[j]:
            return float(v[j - 1]), float(v[j])
    return None


def steady_state_vmax_L0_per_s(params: HalfSarcomereParams, dt_s: float | None = None,
                               f_act: float = 1.0, backend: str = "auto") -> float:
    """Unloaded steady-state shortening velocity (L0/s): where steady bridge force falls to 0.

    Any constant offset force (``passive_offset_N_per_m2``) is removed first: this is the
    speed at which the bridges themselves bear nothing. Found on a geometric velocity grid
    from 1e-4 to 100 L0/s, then refined on a linear grid inside the bracket and
    interpolated. NaN if the force never falls to zero there.
    """
    p = params.replace(passive_offset_N_per_m2=0.0)
    v = np.geomspace(1e-4, 100.0, 49)
    F = steady_force_velocity(p, v, dt_s, f_act, backend=backend)["force_over_isometric"]
    br = _first_zero(v, F)
    if br is None:
        return math.nan
    v2 = np.linspace(br[0], br[1], 17)
    F2 = steady_force_velocity(p, v2, dt_s, f_act, backend=backend)["force_over_isometric"]
    br2 = _first_zero(v2, F2)
    if br2 is None:
        return br[1]
    j = int(np.searchsorted(v2, br2[1]))
    f1, f2 = F2[j - 1], max(F2[j], 0.0)
    return float(v2[j - 1] + f1 * (v2[j] - v2[j - 1]) / (f1 - f2)) if f1 != f2 else br2[1]
