"""The process shell shared by the ``muscle_node`` and ``protocol_player`` entry points.

:func:`run_node` installs SIGINT/SIGTERM handlers that only set a stop flag (a second
signal raises KeyboardInterrupt, so a stuck shutdown can still be interrupted),
initialises rclpy without its own signal handlers, constructs the node, spins it until
the flag is set or a loop condition ends (checked after every executor wake-up, and at
least every ``poll_s`` seconds of wall time), and shuts down cleanly. A signal wakes the
executor at once (:class:`_SignalWaker`), so ``poll_s`` can be long: the executor of a
node that ticks on a thread of its own then rarely takes the interpreter lock from it.
Exit codes: 0 for a clean exit or a stop signal,
2 for malformed ``--ros-args`` or a start-up error (one line on stderr, no traceback).

rclpy is imported inside :func:`run_node`, so importing this module needs no ROS.

Start-up: the console scripts enter through :mod:`xbridge_ros.ros.entry_points`, whose
functions install the stop handlers as their first statement, before this module, the
node module and rclpy are imported (rclpy's import alone takes ~0.5 s), so a SIGINT in
the first moments ends the process with one line instead of a KeyboardInterrupt
traceback (or an ImportError from an interrupted C-extension import);
:func:`~xbridge_ros.ros.entry_points.launch` then imports the node module, which imports
this module. :func:`run_node` installs its own handlers before its
rclpy import and keeps a stop that arrived earlier. Bad values of rclpy's own parameters
(``-p use_sim_time:=maybe``, rclpy raises while constructing the node) are one line and
exit 2 like the nodes' own start-up errors.
"""

from __future__ import annotations

import faulthandler
import gc
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from . import entry_points
from .entry_points import launch  # noqa: F401  (its old home; the entry functions' own)

T = TypeVar("T")


def muscle_node_main() -> int:
    """``muscle_node`` as console scripts generated before :mod:`.entry_points` enter it."""
    return entry_points.muscle_node()


def protocol_player_main() -> int:
    """``protocol_player`` as console scripts generated before :mod:`.entry_points`."""
    return entry_points.protocol_player()


def _rclpy_parameter_errors() -> tuple[type[BaseException], ...]:
    """rclpy's exceptions for a bad value of a parameter rclpy declares itself
    (``use_sim_time:=maybe`` raises InvalidParameterTypeException in Node())."""
    from rclpy.exceptions import ParameterException
    return (ParameterException,)


def run_node(label: str, factory: Callable[[], T],
             startup_errors: tuple[type[BaseException], ...], *,
             ros_node: Callable[[T], Any], make_executor: Callable[[T], Any],
             destroy: Callable[[T], None], args: Sequence[str] | None = None,
             poll_s: float = 0.1, keep_spinning: Callable[[T], bool] | None = None,
             after_spin: Callable[[T], None] | None = None,
             on_exit: Callable[[T], None] | None = None,
             stopped_during_startup: str | None = None) -> int:
    """Run one node process from signal set-up to rclpy shutdown; returns the exit code.

    Args:
        label: prefix of the process's stderr lines, printed as ``[label]``.
        factory: builds the node object (after rclpy is initialised).
        startup_errors: exception types of ``factory`` that mean bad parameters or an
            unusable source: one line ``[label] error: ...`` on stderr, exit code 2.
        ros_node: the rclpy Node of the object ``factory`` returned (added to the executor).
        make_executor: the executor for the object (called once, before spinning).
        destroy: destroys the object's node (after the executor is shut down).
        args: command-line arguments for ``rclpy.init`` (None: ``sys.argv``).
        poll_s: longest time one ``spin_once`` blocks before the stop flag is checked, s.
        keep_spinning: further loop condition (None: spin until stopped).
        after_spin: called when the loop ended without an exception (e.g. a final flush).
        on_exit: called on every exit after spinning started, before the executor is shut
            down (e.g. close recorders and log a summary).
        stopped_during_startup: if given, the message printed (as ``[label] ...``) when a
            signal arrives while ``factory`` runs, and the process then exits 0 without
            spinning; if None, a second signal during start-up exits 0 silently and a
            first one just ends the spin loop at once.
    """
    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        if stop.is_set():
            signal.signal(signum, signal.SIG_DFL)
            raise KeyboardInterrupt
        stop.set()

    # before the rclpy import (~0.5 s): a signal meanwhile only sets the flag
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    if entry_points.stop_requested:  # (checked after the swap: none falls in between)
        stop.set()
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    if stop.is_set():  # stopped while importing: nothing started yet
        if stopped_during_startup is not None:
            print(f"[{label}] {stopped_during_startup}", file=sys.stderr)
        return 0
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # malformed --ros-args: rcl says why on stderr already
        print(f"[{label}] error: cannot initialise ROS: {str(exc).splitlines()[0]}",
              file=sys.stderr)
        return 2
    try:
        obj = factory()
    except startup_errors + _rclpy_parameter_errors() as exc:
        print(f"[{label}] error: {_one_line(exc)}", file=sys.stderr)
        # Exit without tearing DDS down: destroying publishers while discovery runs can
        # deadlock inside Fast DDS (seen with ten processes starting on one domain), and
        # there is nothing to flush.
        entry_points.exit_now(2)
    except KeyboardInterrupt:  # a second SIGINT/SIGTERM while still starting up
        if stopped_during_startup is not None:
            print(f"[{label}] {stopped_during_startup}", file=sys.stderr)
        rclpy.try_shutdown()
        return 0
    if stopped_during_startup is not None and stop.is_set():
        print(f"[{label}] {stopped_during_startup}", file=sys.stderr)
        if on_exit is not None:
            on_exit(obj)  # e.g. finish a recording opened at start-up
        destroy(obj)
        rclpy.try_shutdown()
        return 0
    executor = make_executor(obj)
    node = ros_node(obj)
    executor.add_node(node)
    # Start-up's objects (modules, node, model) go to the collector's permanent generation:
    # its full collections stop traversing them, which under a command flood paused the
    # tick thread for 50-114 ms a few times a minute (and then skipped ticks).
    gc.collect()
    gc.freeze()
    waker = _SignalWaker.start(executor)
    try:
        while (not stop.is_set() and (keep_spinning is None or keep_spinning(obj))
               and rclpy.ok()):
            executor.spin_once(timeout_sec=poll_s)
        if after_spin is not None:
            after_spin(obj)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # A stuck shutdown must not keep the process. After TEARDOWN_TIMEOUT_S a watchdog
        # thread exits with 0 if on_exit (the process's own work: recordings, summary)
        # finished, else 1 (the DDS teardown below can deadlock inside Fast DDS). If no
        # Python thread can run any more (a thread blocked in C holding the GIL, seen
        # once when a sibling process was SIGKILLed at the same moment), faulthandler's
        # C-level timer writes every thread's stack to stderr and exits with 1 after
        # STUCK_EXIT_S.
        exit_done = threading.Event()
        faulthandler.dump_traceback_later(STUCK_EXIT_S, exit=True)
        watchdog = threading.Timer(TEARDOWN_TIMEOUT_S, _stuck_exit, args=(label, exit_done))
        watchdog.daemon = True
        watchdog.start()
        if waker is not None:
            waker.close()
        if on_exit is not None:
            on_exit(obj)  # recordings are closed and summaries printed here
        exit_done.set()
        executor.shutdown(timeout_sec=1.0)
        destroy(obj)
        rclpy.try_shutdown()
        watchdog.cancel()
        faulthandler.cancel_dump_traceback_later()
    return 0


class _SignalWaker:
    """Wakes the spin loop when SIGINT/SIGTERM arrives.

    The main thread spends its time inside ``rcl_wait`` without the GIL, where Python
    signal handlers cannot run. CPython's C-level handler still writes the signal number
    to the wakeup fd (``signal.set_wakeup_fd``); a thread blocked reading it gives the
    executor an empty task (``create_task`` is thread-safe and makes ``spin_once``
    return, with the SingleThreadedExecutor and the EventsExecutor alike; ``wake()``
    does not), and the Python handler runs at once. Use :meth:`start` (None where it
    cannot be installed: not the main thread).
    """

    def __init__(self, executor: Any) -> None:
        self._r, self._w = os.pipe()
        os.set_blocking(self._w, False)
        self._executor = executor
        self._old_fd = signal.set_wakeup_fd(self._w, warn_on_full_buffer=False)
        self._thread = threading.Thread(target=self._run, name="signal_waker", daemon=True)
        self._thread.start()

    @classmethod
    def start(cls, executor: Any) -> _SignalWaker | None:
        if threading.current_thread() is not threading.main_thread():
            return None
        return cls(executor)

    def _run(self) -> None:
        while True:
            try:
                data = os.read(self._r, 64)
            except OSError:
                return
            if not data:  # close(): the write end is gone
                return
            try:
                self._executor.create_task(_nothing)
            except Exception:  # the executor is shutting down: nothing left to wake
                return

    def close(self) -> None:
        """Restore the previous wakeup fd and end the thread (main thread)."""
        signal.set_wakeup_fd(self._old_fd)
        os.close(self._w)
        self._thread.join(timeout=1.0)
        os.close(self._r)


def _nothing() -> None:
    """The task that wakes the executor."""


#: Longest time the shutdown (on_exit, then the ROS/DDS teardown) may take after the spin
#: loop ends before the process exits anyway, s.
TEARDOWN_TIMEOUT_S = 10.0
#: Shutdown time after which the Python stacks of all threads are written to stderr and
#: the process exits with 1 even if no Python thread can run, s (> TEARDOWN_TIMEOUT_S).
STUCK_EXIT_S = 12.0


def _stuck_exit(label: str, exit_done: threading.Event) -> None:
    """The shutdown watchdog fired: exit 0 if only the DDS teardown hung, else 1."""
    if not exit_done.is_set():
        print(f"[{label}] error: shutdown stuck for {TEARDOWN_TIMEOUT_S:g} s before its "
              "recordings and summary were done; exiting", file=sys.stderr)
    entry_points.exit_now(0 if exit_done.is_set() else 1)


def _one_line(exc: BaseException) -> str:
    """The first line of an exception's message (rclpy's parameter exceptions keep a
    message string as their first argument; ``str()`` of them shows a tuple)."""
    text = exc.args[0] if len(exc.args) > 1 and isinstance(exc.args[0], str) else str(exc)
    text = text.splitlines()[0] if text else type(exc).__name__
    if type(exc).__module__.startswith("rclpy"):
        text = f"bad parameter: {text} (bool parameters take true or false)" \
            if "BOOL" in text else f"bad parameter: {text}"
    return text

