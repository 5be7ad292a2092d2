"""The error a subcommand raises for a mistake the user can fix (one line, exit 2); it
lives in :mod:`xbridge_ros.errors` so the layers under ``cli`` can raise it too."""

from __future__ import annotations

from ..errors import UserError

__all__ = ["UserError"]
