"""Checks of step inputs (time steps, activations, lengths, forces), one wording for all.

Every model of the core (:mod:`~xbridge_ros.core.model`,
:mod:`~xbridge_ros.core.force_control`, :mod:`~xbridge_ros.core.mtu`,
:mod:`~xbridge_ros.core.activation`, :mod:`~xbridge_ros.core.spindle`,
:mod:`~xbridge_ros.core.driver`) checks its inputs with these functions, so a bad
input gets the same one-line :class:`ModelInputError` wherever it enters, naming the
input (``name``, used verbatim, e.g. ``"dt_s"`` or ``"command activation"``) and its
value. Scalar checks return the value as a float; array checks take float64 arrays
and name the first bad element's cell (and step).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "ModelInputError", "check_fractions", "check_lengths", "check_series", "concentration_M",
    "finite", "fraction", "length", "number", "scalar", "series", "time_step_s", "vector",
]


class ModelInputError(ValueError):
    """A step input (dt, activation, command length) is invalid; the message names it."""


# ------------------------------------------------------------------ scalars
def number(value: Any, name: str, allow_bool: bool = True) -> float:
    """value as a float, or ModelInputError "<name>=<value> is not a number"."""
    if not allow_bool and isinstance(value, bool):
        raise ModelInputError(f"{name}={value!r} is not a number")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ModelInputError(f"{name}={value!r} is not a number") from None


def time_step_s(value: Any, name: str = "dt_s") -> float:
    """A finite time step > 0 s, as a float."""
    try:
        dt = float(value)
    except (TypeError, ValueError):
        raise ModelInputError(f"{name}={value!r} is not a number") from None
    if not (math.isfinite(dt) and dt > 0):
        raise ModelInputError(f"{name}={value!r} must be a finite time step > 0 s")
    return dt


def fraction(value: Any, name: str, allow_bool: bool = True) -> float:
    """A finite fraction in [0, 1] (activation, fusimotor drive), as a float."""
    v = number(value, name, allow_bool)
    if not 0.0 <= v <= 1.0:  # also NaN
        raise ModelInputError(f"{name}={value!r} must be finite and in [0, 1]")
    return v


def finite(value: Any, name: str, allow_bool: bool = True) -> float:
    """A finite number, as a float."""
    v = number(value, name, allow_bool)
    if not math.isfinite(v):
        raise ModelInputError(f"{name}={value!r} must be finite")
    return v


def length(value: Any, name: str, unit: str = "nm", allow_bool: bool = True) -> float:
    """A finite length > 0 (in ``unit``), as a float."""
    v = number(value, name, allow_bool)
    if not (math.isfinite(v) and v > 0):
        raise ModelInputError(f"{name}={value!r} must be a finite length > 0 {unit}")
    return v


def concentration_M(value: Any, name: str, allow_bool: bool = True) -> float:
    """A finite concentration >= 0 mol/L, as a float."""
    v = number(value, name, allow_bool)
    if not (math.isfinite(v) and v >= 0):
        raise ModelInputError(f"{name}={value!r} must be a finite concentration >= 0 mol/L")
    return v


def scalar(value: Any, name: str) -> None:
    """Refuse an array where one number is expected ("<name>=... must be a scalar")."""
    if np.ndim(value) != 0:
        raise ModelInputError(f"{name}={value!r} must be a scalar")


# ------------------------------------------------------------------- arrays
def vector(value: Any, name: str, n: int, what: str = "cells") -> np.ndarray:
    """A scalar (the same for all) or n values, as a new float64 array of shape (n,)."""
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelInputError(f"{name}={value!r} is not a number") from None
    if v.ndim == 0:
        return np.full(n, float(v))
    v = v.reshape(-1)
    if v.shape != (n,):
        raise ModelInputError(f"{name} has {v.size} values, the batch has {n} {what}")
    return v.copy()


def check_fractions(v: np.ndarray, name: str, what: str = "cell") -> None:
    """Every value of a (N,) array a finite fraction in [0, 1]."""
    if v.size and v.min() >= 0.0 and v.max() <= 1.0:  # the common case: two reductions
        return                                        # (a NaN fails both comparisons)
    bad = ~((v >= 0.0) & (v <= 1.0))  # also catches NaN
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ModelInputError(
            f"{name}={float(v[i])!r} ({what} {i}) must be finite and in [0, 1]")


def check_lengths(v: np.ndarray, name: str, unit: str = "nm") -> None:
    """Every value of a (N,) array a finite length > 0."""
    if v.size and v.min() > 0 and v.max() < math.inf:  # the common case (NaN fails both)
        return
    bad = ~(np.isfinite(v) & (v > 0))
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ModelInputError(
            f"{name}={float(v[i])!r} (cell {i}) must be a finite length > 0 {unit}")


def series(value: Any, name: str, n: int) -> np.ndarray:
    """A (T,) or (T, n) input as a C-contiguous float64 (T, n) array (a copy)."""
    try:
        v = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelInputError(f"{name}={value!r} is not a series of numbers") from None
    if v.ndim == 1:
        v = v[:, None]
    if v.ndim != 2 or v.shape[1] not in (1, n):
        raise ModelInputError(f"{name} has shape {v.shape}; need (T,) or (T, {n})")
    return np.ascontiguousarray(np.broadcast_to(v, (v.shape[0], n)))


def check_series(f_act: np.ndarray, cmd_length_nm: np.ndarray) -> None:
    """(T, N) activations in [0, 1] and command lengths > 0 nm, with as many steps."""
    if f_act.shape[0] != cmd_length_nm.shape[0]:
        raise ModelInputError(f"f_act has {f_act.shape[0]} steps but cmd_length_nm has "
                              f"{cmd_length_nm.shape[0]}")
    bad = ~((f_act >= 0.0) & (f_act <= 1.0))
    if np.any(bad):
        k, i = np.argwhere(bad)[0]
        raise ModelInputError(f"f_act={float(f_act[k, i])!r} (step {k}, cell {i}) must be "
                              "finite and in [0, 1]")
    bad = ~(np.isfinite(cmd_length_nm) & (cmd_length_nm > 0))
    if np.any(bad):
        k, i = np.argwhere(bad)[0]
        raise ModelInputError(f"cmd_length_nm={float(cmd_length_nm[k, i])!r} (step {k}, "
                              f"cell {i}) must be a finite length > 0 nm")
