"""Attachment and detachment rate functions of the two-state model (s^-1).

A rate set maps the strain grid x (nm) to the attachment rate into each bin,
f(x), and the detachment rate out of it, g(x), both in s^-1 and capped at
``max_rate_per_s``. The set is chosen by ``HalfSarcomereParams.rate_set``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .params import HalfSarcomereParams, ParameterError


def strain_grid_nm(params: HalfSarcomereParams) -> np.ndarray:
    """The cross-bridge strain bins, nm (``n_bins`` points from x_min_nm to x_max_nm)."""
    return params.x_min_nm + params.dx_nm * np.arange(params.n_bins, dtype=np.float64)


def _thesis(p: HalfSarcomereParams, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # nm^2 -> m^2 is the factor 1e18 in the denominator
    f = p.attach_rate_per_s * p.dx_nm * np.exp(
        -p.attach_width_factor * p.k_cb_N_per_m * x**2 / (1e18 * p.kT_J))
    g = np.full_like(x, p.detach_base_per_s)
    low = x < p.detach_neg_x_nm
    high = x >= p.detach_pos_x_nm
    g[low] = p.detach_base_per_s + p.detach_offset_per_s + np.abs(
        p.detach_neg_coeff_per_s_nm3 * (x[low] - p.detach_neg_x_nm) ** 3)
    g[high] = p.detach_base_per_s + p.detach_offset_per_s + \
        p.detach_pos_coeff_per_s_nm3 * (x[high] - p.detach_pos_x_nm) ** 3
    return f, g


def _thesis_cliff(p: HalfSarcomereParams, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # the thesis shapes, with a forcible-detachment cliff on the stretch side (docs/model.md)
    f, g = _thesis(p, x)
    g[x >= p.detach_cliff_x_nm] = p.detach_cliff_per_s
    return f, g


def _gaussian_quartic(p: HalfSarcomereParams, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f = p.k1_per_s * p.dx_nm * np.exp(-p.k_cb_N_per_m * x**2 / (2e18 * p.kT_J))
    g = p.k2_per_s + p.k3_per_s_nm4 * (x + p.x_ps_nm) ** 4
    return f, g


RATE_FUNCTIONS: dict[str, Callable[[HalfSarcomereParams, np.ndarray],
                                   tuple[np.ndarray, np.ndarray]]] = {
    "thesis": _thesis,
    "gaussian_quartic": _gaussian_quartic,
    "thesis_cliff": _thesis_cliff,
}


def rates_per_s(params: HalfSarcomereParams) -> tuple[np.ndarray, np.ndarray]:
    """(f, g): attachment and detachment rates on the strain grid, s^-1, capped.

    Detachment must be positive everywhere (the exact per-step update divides
    by it); a rate set that gives g <= 0 anywhere raises :class:`ParameterError`.
    """
    x = strain_grid_nm(params)
    f, g = RATE_FUNCTIONS[params.rate_set](params, x)
    f = np.minimum(f, params.max_rate_per_s)
    g = np.minimum(g, params.max_rate_per_s)
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(g))):
        raise ParameterError(f"rate_set={params.rate_set!r} gives non-finite rates")
    if np.any(g <= 0):
        raise ParameterError(
            f"rate_set={params.rate_set!r} gives detachment rate <= 0 at "
            f"x={x[np.argmax(g <= 0)]:.3g} nm; every detachment rate must be > 0")
    return f, g
