"""Throttled reporting of repeated warnings, counting what is suppressed (no rclpy)."""

from __future__ import annotations

import time
from collections.abc import Callable


class ThrottledReporter:
    """Emit a repeated message at most once per interval, counting the suppressed ones.

    Args:
        interval_s: minimum time between two emitted messages, s.
        emit: called with the message text (e.g. a logger's ``warning``).
        clock: monotonic time source in s (default :func:`time.monotonic`).
    """

    def __init__(self, interval_s: float, emit: Callable[[str], object],
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.interval_s = float(interval_s)
        self._emit = emit
        self._clock = clock
        self._last: float | None = None
        self.suppressed = 0
        self.total = 0

    def report(self, message: str) -> bool:
        """Count one occurrence; emit it (with the suppressed count) unless throttled."""
        self.total += 1
        now = self._clock()
        if self._last is not None and now - self._last < self.interval_s:
            self.suppressed += 1
            return False
        if self.suppressed:
            message = f"{message} ({self.suppressed} similar message(s) suppressed)"
        self._last = now
        self.suppressed = 0
        self._emit(message)
        return True
