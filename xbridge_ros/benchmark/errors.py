"""The benchmark's one error class: a bad input, reported as one line."""

from __future__ import annotations


class BenchmarkError(ValueError):
    """Unknown experiment or model, a params file that does not load, a bad data table."""
