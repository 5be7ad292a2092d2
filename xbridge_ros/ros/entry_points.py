"""The node executables' console-script entry points: stop handlers before anything else.

``muscle_node``, ``protocol_player`` and ``body_node`` enter here. A Ctrl-C in the first
moments of a process must end it with one line, not a KeyboardInterrupt traceback, so
each entry function's first statement makes SIGINT/SIGTERM set a stop flag; only then
does :func:`launch` import the node module (rclpy's import alone takes ~0.5 s; the node
module imports :mod:`xbridge_ros.ros.node_process`, the process shell, which reads the
flag here) and check the flag. This module imports no other module of the package, so
it sits under the process shell and the nodes (the layer contract, .importlinter).

What runs before the handlers is kept to the console script's own lines and the imports
of ``xbridge_ros``, ``xbridge_ros.ros`` and this module (well under a millisecond):
nothing is imported here at module level but ``os``, ``sys`` and the interpreter's C
module ``_signal`` (all loaded by the interpreter's start-up already; the ``signal``
wrapper would add its enums, ~0.7 ms), and no other project module. The interpreter's
own start-up before the script (``site`` and the environment's ``.pth`` files, ~20 ms
here) is outside a package's reach (docs/muscle_node.md, "Shutdown and hooks").

A second signal before the node's own handlers are installed exits at once (status 0).
"""

# (no ``from __future__ import annotations``: it is an import at run time too)
import os
import sys

try:
    import _signal as _sig  # CPython's C module behind ``signal``, already imported
except ImportError:  # pragma: no cover - another interpreter
    import signal as _sig

#: True once a SIGINT/SIGTERM arrived before the node's own handlers were installed.
stop_requested = False


def _on_signal(signum: int, frame: object) -> None:
    global stop_requested
    if stop_requested:  # a second signal while starting up: exit at once, quietly
        exit_now(0)
    stop_requested = True


def install_stop_handlers() -> bool:
    """Make SIGINT/SIGTERM set :data:`stop_requested` (main thread only; False elsewhere)."""
    try:
        _sig.signal(_sig.SIGINT, _on_signal)
        _sig.signal(_sig.SIGTERM, _on_signal)
    except ValueError:  # not the main thread (of the main interpreter)
        return False
    return True


def exit_now(status: int) -> None:
    """Flush stdout/stderr and end the process at once with ``status``."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # a closed pipe: nothing more to say
            pass
    os._exit(status)


def launch(module: str, label: str) -> int:
    """Import ``module`` (slow: rclpy) and return its ``main()``, with the early stop
    handlers installed (the entry functions below installed them already); a signal
    before ``main()`` installs its own ends with one line, exit 0. (The import goes
    through ``__import__``, as an import statement does, not importlib.import_module:
    the same module, and the interpreter's ``import`` audit event, on which
    tests/test_early_sigint.py sends its SIGINT, is raised for it too.)"""
    install_stop_handlers()
    mod = None
    if not stop_requested:
        __import__(module)
        mod = sys.modules[module]
    if mod is None or stop_requested:
        print(f"[{label}] stopped during start-up", file=sys.stderr)
        return 0
    return int(mod.main() or 0)


def muscle_node() -> int:
    """Entry point of the ``muscle_node`` executable."""
    install_stop_handlers()
    return launch("xbridge_ros.ros.muscle_node", "muscle_node")


def protocol_player() -> int:
    """Entry point of the ``protocol_player`` executable."""
    install_stop_handlers()
    return launch("xbridge_ros.ros.protocol_player", "protocol_player")


def body_node() -> int:
    """Entry point of the ``body_node`` executable."""
    install_stop_handlers()
    return launch("xbridge_ros.ros.body_node", "body_node")
