"""Run the model over whole protocols: time series in, time series out.

A protocol is a uniform time step dt (s) and, per step, the activation f_act
(fraction) and the commanded half-sarcomere length (nm). The model starts at
rest (no heads bound, activation 0) at the first command's length unless an
initial length or state is given; row k of the output is the state after the
step that applied row k of the input.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .model import HalfSarcomereBatch, ModelInputError
from .params import HalfSarcomereParams

#: Output series of :func:`simulate`, in column order, with their units.
OUTPUT_COLUMNS = {
    "cmd_length": "nm", "hs_length": "nm", "f_bound": "fraction", "force": "N m^-2",
    "force_active": "N m^-2", "force_passive": "N m^-2", "f_overlap": "fraction",
    "f_act": "fraction", "slack": "0/1",
}


def simulate(params: HalfSarcomereParams | list[HalfSarcomereParams] | str, dt_s: float,
             f_act: Any, cmd_length_nm: Any, initial_length_nm: Any = None,
             state: dict[str, Any] | None = None,
             model: HalfSarcomereBatch | None = None) -> dict[str, np.ndarray]:
    """Simulate T steps of N half-sarcomeres.

    Args:
        params: parameter set(s) or preset name (ignored when ``model`` is given).
        dt_s: time step, s.
        f_act: activations, shape (T,) or (T, N), fraction 0..1.
        cmd_length_nm: commanded lengths, shape (T,) or (T, N), nm.
        initial_length_nm: resting length(s) at the start, nm; default the first command.
        state: a :meth:`HalfSarcomereBatch.get_state` to start from instead of rest.
        model: an existing batch to advance (its state is used and changed).

    Returns:
        A dict of arrays of shape (T,) for one cell (1-D inputs) or (T, N): the
        keys of :data:`OUTPUT_COLUMNS` plus ``t`` (s, time after each step).
    """
    fa = np.asarray(f_act, dtype=np.float64)
    cmd = np.asarray(cmd_length_nm, dtype=np.float64)
    squeeze = fa.ndim == 1 and cmd.ndim == 1
    if fa.ndim == 1:
        fa = fa[:, None]
    if cmd.ndim == 1:
        cmd = cmd[:, None]
    if fa.shape[0] != cmd.shape[0]:
        raise ModelInputError(
            f"f_act has {fa.shape[0]} steps but cmd_length_nm has {cmd.shape[0]}")
    T = fa.shape[0]
    n_cells = max(fa.shape[1], cmd.shape[1])
    fa = np.broadcast_to(fa, (T, n_cells))
    cmd = np.broadcast_to(cmd, (T, n_cells))
    if model is None:
        if T == 0:
            raise ModelInputError("a protocol needs at least one step")
        if initial_length_nm is None:
            initial_length_nm = cmd[0]
        if isinstance(params, list):
            model = HalfSarcomereBatch(params, initial_length_nm=initial_length_nm)
        else:
            model = HalfSarcomereBatch(params, n_cells, initial_length_nm=initial_length_nm)
        if state is not None:
            model.set_state(state)
    # HalfSarcomereBatch.run: every step inside the compiled kernel on the numba
    # backend, a loop over step() on numpy; the same outputs as stepping here
    res = model.run(dt_s, fa, cmd)
    out = {key: res[key] for key in OUTPUT_COLUMNS}
    out["t"] = res["t"]
    if squeeze:
        return {key: (v if key == "t" else v[:, 0]) for key, v in out.items()}
    return out
