"""The error for a mistake the user can fix: reported as one line, exit status 2.

It sits under every layer (beside :mod:`xbridge_ros.resources`), so that any of them can
raise it; :mod:`xbridge_ros.cli.main` catches it. ``xbridge_ros.cli.errors`` re-exports it.
"""

from __future__ import annotations


class UserError(Exception):
    """An error to report as one line, without a traceback."""
