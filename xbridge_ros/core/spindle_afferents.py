"""The afferent firing of a muscle spindle from its fibers' forces (ROS-free).

:func:`afferent_rates` is the last line of :mod:`xbridge_ros.core.spindle`'s formulas
(its module doc), on its own so that :mod:`xbridge_ros.core.kernels` can compile it without
importing the spindle (which builds on :mod:`xbridge_ros.core.model` and so on the kernels).
``xbridge_ros.core.spindle`` re-exports both names.
"""

from __future__ import annotations

import numpy as np

#: The afferent constants of :func:`afferent_rates` (the rows of its ``k``): SpindleParams
#: fields.
AFFERENT_FIELDS = (
    "dynamic_threshold_bag_N_per_m2", "static_threshold_chain_N_per_m2",
    "k_dynamic_bag_spikes_per_s_per_N_per_m2", "k_yank_bag_spikes_per_s_per_N_per_m2_per_s",
    "yank_threshold_N_per_m2_per_s", "k_static_chain_spikes_per_s_per_N_per_m2",
    "ia_occlusion_factor", "ia_threshold_spikes_per_s",
    "ii_k_chain_spikes_per_s_per_N_per_m2", "ii_k_bag_spikes_per_s_per_N_per_m2",
    "ii_threshold_spikes_per_s", "max_rate_spikes_per_s")


def afferent_rates(F_bag: np.ndarray, F_chain: np.ndarray, yank_f: np.ndarray,
                   k: np.ndarray) -> tuple[np.ndarray, ...]:
    """(yank, D, S, Ia, II) of N spindles (the module doc's formulas), arrays (N,).

    F_bag, F_chain: fiber forces, N m^-2; yank_f: the filtered yank, N m^-2 s^-1; k:
    (12, N) constants, rows :data:`AFFERENT_FIELDS`. Plain array code that numba
    compiles too (``kernels.afferent_rates``): the same operations, the same floats.
    """
    yank = np.maximum(0.0, yank_f)
    bag_above = np.maximum(0.0, F_bag - k[0])
    chain_above = np.maximum(0.0, F_chain - k[1])
    D = k[2] * bag_above + k[3] * np.maximum(0.0, yank - k[4])
    S = k[5] * chain_above
    ia = np.maximum(D, S) + k[6] * np.minimum(D, S) - k[7]
    ii = k[8] * chain_above + k[9] * bag_above - k[10]
    # rectify (a NaN, impossible with valid fiber forces, would also map to 0) and saturate
    ia = np.minimum(np.where(ia > 0.0, ia, 0.0), k[11])
    ii = np.minimum(np.where(ii > 0.0, ii, 0.0), k[11])
    return yank, D, S, ia, ii
