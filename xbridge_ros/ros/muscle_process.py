"""The muscle_node process around the node: its timing constants, the stop during
start-up and the executor it spins with (:func:`xbridge_ros.ros.muscle_node.main` uses
them; ROS entities are the node's, :mod:`xbridge_ros.ros.muscle_node`)."""

from __future__ import annotations

import sys
from typing import Any

from rclpy.executors import SingleThreadedExecutor

#: Longest time the spin loop blocks without checking its stop conditions, s (steady
#: clock, so that a node under sim time with a stopped /clock is still woken). A stop
#: signal wakes the loop at once (node_process); a tick error is seen within this time.
#: Long, because every wake-up of the executor holds the interpreter lock for a while,
#: which the tick thread then waits for (10 wake-ups/s doubled the tick jitter p99).
STOP_POLL_S = 1.0
#: Longest wait of :meth:`MuscleNode.close` for the tick thread and for the lock, s.
CLOSE_TIMEOUT_S = 2.0
#: The muscle_node process's GIL switch interval, s (Python's default is 0.005).
SWITCH_INTERVAL_S = 0.0001


class _StartupStop:
    """SIGINT/SIGTERM while :func:`main` builds the node: the process ends at once.

    Building a node of 1000 muscles takes tens of seconds (thousands of DDS entities) and
    destroying it as long; the process's own handlers only set a flag, so a Ctrl-C meant
    waiting for both. While armed (from the start of the build until a recording is about
    to be opened: nothing is then open that a stop must close) a signal prints
    ``stopped during start-up`` and exits with status 0 without tearing DDS down, as a
    start-up error does. Disarmed, the handlers before it are back in charge (the flag).
    """

    def __init__(self) -> None:
        self._previous: dict[int, Any] = {}

    def arm(self) -> None:
        import signal

        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._on_signal)

    def disarm(self) -> None:
        """Give the signals back to the handlers before :meth:`arm` (idempotent)."""
        import signal

        previous, self._previous = self._previous, {}
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    def _on_signal(self, signum: int, frame: Any) -> None:
        from . import entry_points

        print("[muscle_node] stopped during start-up", file=sys.stderr)
        entry_points.exit_now(0)


#: Armed by :func:`main` while the node is built (a no-op in other processes).
STARTUP_STOP = _StartupStop()


def make_executor(kind: str = "single_threaded") -> Any:
    """The executor of the ``muscle_node`` process (``MuscleNode.executor_kind``, from the
    parameter ``executor``).

    ``single_threaded``: a SingleThreadedExecutor (under sim time, and on request); its
    Python wait-set handling costs about 0.15 ms per wake-up (an empty 1 kHz rclpy timer
    alone takes about 35 % of a core here). ``events`` (the default on the wall clock):
    rclpy's experimental EventsExecutor, which waits and takes messages in C++; wall
    clock only.
    """
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()
