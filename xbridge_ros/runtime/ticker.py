"""A wall-clock tick thread (no rclpy import): the muscle node's low-overhead tick source.

An rclpy timer costs the executor a full wait-set round trip per tick (about a third of
a core at 1 kHz on a 2-core VM, before any work). :class:`WallTicker` instead runs its
callback on a thread of its own that sleeps to each deadline of a fixed grid on the
monotonic clock (``time.sleep`` is ``clock_nanosleep`` on Linux), so the executor only
wakes for commands and services. The callback runs under a lock the owner shares with
its other callbacks, so ticks and commands never interleave.

Deadlines lie on the grid ``start + k * period_ns``. A tick that wakes more than one
period late does not fire the missed ticks; the ticks after it stay on the grid (the
owner's step schedule, which reads its own clock, makes up the model time). Keeping the
grid's phase matters: the muscle node places its step boundaries midway between ticks.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
import threading
import time
from collections.abc import Callable

#: Longest single sleep, s: bounds how long :meth:`WallTicker.cancel` waits for the
#: thread at slow tick rates.
MAX_SLEEP_S = 0.05
#: Timer slack of the tick thread, ns (Linux ``PR_SET_TIMERSLACK``; the default of 50 us
#: lets every sleep overshoot by up to that much). Set from the environment variable
#: ``XBRIDGE_ROS_TIMER_SLACK_NS`` if given.
TIMER_SLACK_NS = int(os.environ.get("XBRIDGE_ROS_TIMER_SLACK_NS", "1000"))
_PR_SET_TIMERSLACK = 29


def set_thread_timer_slack(ns: int) -> bool:
    """Set the calling thread's timer slack to ``ns`` nanoseconds (Linux); False if the
    platform has no such setting or refuses it."""
    if not sys.platform.startswith("linux") or ns <= 0:
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(int(ns)), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


class WallTicker:
    """Call ``callback()`` every ``period_ns`` nanoseconds of monotonic time on a thread.

    Args:
        period_ns: tick period, ns (> 0); :attr:`timer_period_ns` may be changed while
            running (takes effect from the next deadline).
        callback: the tick; runs with ``lock`` held.
        lock: shared with the owner's other callbacks (a ``threading.Lock``/``RLock``).
        on_error: called with the exception if ``callback`` raises; ticking then stops
            (the exception is also kept in :attr:`error`).
        name: thread name.
    """

    def __init__(self, period_ns: int, callback: Callable[[], None],
                 lock: threading.Lock | threading.RLock, *,
                 on_error: Callable[[BaseException], None] | None = None,
                 name: str = "tick") -> None:
        if int(period_ns) <= 0:
            raise ValueError(f"period_ns={period_ns} must be > 0")
        #: Tick period, ns (the attribute name of rclpy's Timer, so owners treat both alike).
        self.timer_period_ns = int(period_ns)
        self._callback = callback
        self._lock = lock
        self._on_error = on_error
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        #: The exception that stopped ticking, or None.
        self.error: BaseException | None = None
        #: Ticks fired so far.
        self.ticks = 0

    @property
    def running(self) -> bool:
        """True while the thread runs."""
        return self._thread.is_alive()

    def start(self) -> None:
        """Start ticking; the first tick is one period from now."""
        self._thread.start()

    def cancel(self, timeout_s: float | None = None) -> bool:
        """Stop ticking and wait for the thread, at most ``timeout_s`` seconds (None: no
        limit); True once it has stopped (idempotent; safe from the callback, which
        returns False as its own thread is still running).

        Do not call it from another thread while holding the lock without a timeout:
        the join would wait for a tick that waits for the lock."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def _run(self) -> None:
        set_thread_timer_slack(TIMER_SLACK_NS)
        mono, sleep, stop = time.monotonic_ns, time.sleep, self._stop
        deadline = mono()
        while not stop.is_set():
            period = self.timer_period_ns
            deadline += period
            now = mono()
            if now - deadline > period:  # over a period late: skip the missed ticks
                deadline += (now - deadline) // period * period
            while (delay := deadline - now) > 0:
                sleep(min(delay * 1e-9, MAX_SLEEP_S))
                if stop.is_set():
                    return
                now = mono()
            try:
                with self._lock:
                    if stop.is_set():
                        return
                    self._callback()
            except BaseException as exc:  # noqa: BLE001 - reported, then ticking stops
                self.error = exc
                stop.set()
                if self._on_error is not None:
                    self._on_error(exc)
                return
            self.ticks += 1
