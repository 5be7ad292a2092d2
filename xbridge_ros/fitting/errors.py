"""The error type of the fitting package, and the check of a spec's numbers that raises it
(:func:`number`: read by the spec and by its targets; ``fitting.spec.number`` re-exports it)."""

from __future__ import annotations

import math
from typing import Any


class FitError(ValueError):
    """A fit spec, a target or a cluster is unusable; ``str(err)`` is one line naming it."""


def number(where: str, value: Any, positive: bool = False) -> float:
    """A spec value as a finite float (``positive``: also > 0); FitError naming ``where``."""
    if isinstance(value, str):  # YAML 1.1 reads 5.0e15 (no sign) as a string
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FitError(f"{where}: {value!r} is not a number")
    v = float(value)
    if not math.isfinite(v):
        raise FitError(f"{where}: {value!r} is not finite")
    if positive and v <= 0:
        raise FitError(f"{where}: {value!r} must be > 0")
    return v
