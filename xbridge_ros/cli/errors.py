"""The error a subcommand raises for a mistake the user can fix (one line, exit 2)."""

from __future__ import annotations


class UserError(Exception):
    """An error to report as one line, without a traceback."""
