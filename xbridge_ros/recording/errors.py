"""The one exception root of the recording package."""

from __future__ import annotations


class RecordingError(Exception):
    """A recording cannot be written or read; ``str(err)`` is a one-line explanation."""
