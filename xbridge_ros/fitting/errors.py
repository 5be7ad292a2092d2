"""The error type of the fitting package."""

from __future__ import annotations


class FitError(ValueError):
    """A fit spec, a target or a cluster is unusable; ``str(err)`` is one line naming it."""
