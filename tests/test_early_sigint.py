"""A SIGINT in a node executable's first moments: exit 0 and one line, not a traceback.

The executables' console scripts call the entry functions of
:mod:`xbridge_ros.ros.entry_points`, whose first statement installs the stop handlers,
before the node module, node_process and rclpy are imported. The window before them
that a package can close, from the console script's first line on, is what these tests
pin down: only ``xbridge_ros``, ``xbridge_ros.ros`` and the entry module are imported
while a SIGINT would still be a KeyboardInterrupt. (Before the script runs, the
interpreter's own start-up, ~20 ms with this environment's ``.pth`` files, is the
interpreter's: a SIGINT there kills the process or fails ``site`` with a traceback; see
docs/muscle_node.md, "Shutdown and hooks", and benchmarks/bench_early_sigint.py.)

The scripts are written from setup.py's entry points as pip writes them
(conftest.console_script), so the tests follow this checkout also where ``.venv/bin``
holds scripts of an older setup.py.
"""

from __future__ import annotations

import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import console_script, sigint_at_import, sigint_while_importing_rclpy

#: All a node executable imports, after its console script started, before its stop
#: handlers are installed.
BEFORE_HANDLERS = {"xbridge_ros", "xbridge_ros.ros", "xbridge_ros.ros.entry_points"}

#: Modules each executable first imports after its handlers are installed, in order: the
#: node module itself (entry_points.launch then does not run its main()), one the node
#: module imports early, and rclpy (imported by the node module, or by main() for
#: protocol_player and body_node); and the process shell, node_process (imported by the
#: node module, or by main()).
TRIGGERS = {
    "muscle_node": ("xbridge_ros.ros.muscle_node", "statistics", "rclpy",
                    "xbridge_ros.ros.node_process"),
    "protocol_player": ("xbridge_ros.ros.protocol_player", "xbridge_ros.ros.parameters",
                        "rclpy", "xbridge_ros.ros.node_process"),
    "body_node": ("xbridge_ros.ros.body_node", "numpy", "rclpy",
                  "xbridge_ros.ros.node_process"),
}
ARGS = {"protocol_player": ("--ros-args", "-p", "protocol:=demo")}


@pytest.fixture
def sigint_not_ignored():
    """Children start with SIGINT at its default (an ignored SIGINT, as in a test run
    started with ``&`` by a shell script, stays ignored across exec: the children would
    ignore the early signals)."""
    old = signal.getsignal(signal.SIGINT)
    if old == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    if old == signal.SIG_IGN:
        signal.signal(signal.SIGINT, old)


@pytest.mark.ros
@pytest.mark.parametrize("exe,trigger", [(exe, t) for exe, ts in TRIGGERS.items() for t in ts])
def test_sigint_at_each_import_after_the_entry_module_is_a_clean_exit(
        ros_domain, tmp_path, exe, trigger) -> None:
    """SIGINT at the moment the executable first imports ``trigger``: exit 0 without a
    traceback, and nothing but BEFORE_HANDLERS imported under Python's default handler.
    (Before: node_process, threading, typing, ... for muscle_node and protocol_player,
    the whole node module, NumPy, MuJoCo and rclpy for body_node.)"""
    script = console_script(exe, tmp_path)
    r, unguarded = sigint_at_import(script, trigger, tmp_path / "unguarded.txt",
                                    args=ARGS.get(exe, ()))
    assert set(unguarded) <= BEFORE_HANDLERS, unguarded
    assert r.returncode == 0, r.stdout
    assert "Traceback" not in r.stdout and "KeyboardInterrupt" not in r.stdout, r.stdout
    if trigger == f"xbridge_ros.ros.{exe}":  # stopped before the node's main()
        assert r.stdout.strip() == f"[{exe}] stopped during start-up", r.stdout


#: A traceback frame: file and source line.
_FRAME = re.compile(r'File "([^"]+)", line \d+, in \S+\n(?:    (.*)\n)?')
#: The package's source files a SIGINT may interrupt (while a console script imports
#: its entry function).
_BEFORE_HANDLERS_FILES = ("__init__.py", "ros/__init__.py", "ros/entry_points.py")


def _beyond_the_entry_module(err: str, script: str) -> list[str]:
    """The frames of the tracebacks in ``err`` that show a KeyboardInterrupt raised after
    the entry module was imported: a package file but those of BEFORE_HANDLERS, or a line
    of the script other than its import of the entry function. (Frames of the
    interpreter's start-up, ``site`` and the modules its ``.pth`` files import, are not.)"""
    import xbridge_ros

    package = str(Path(xbridge_ros.__file__).resolve().parent) + "/"
    bad = []
    for path, line in _FRAME.findall(err):
        if path == script:
            if not (line or "").startswith("from xbridge_ros.ros.entry_points import "):
                bad.append(f"{path}: {line}")
        elif path.startswith(package) and path[len(package):] not in _BEFORE_HANDLERS_FILES:
            bad.append(f"{path}: {line}")
    return bad


def _dropped_by_the_interpreter(err: str) -> bool:
    """The interpreter's default handler raised KeyboardInterrupt where its own start-up
    prints and drops exceptions: in a callback (importlib's module-lock weakref callback
    during the start-up's imports: "Exception ignored in"), or while it checks whether the
    script's path is an import path entry (zipimport: "Failed checking if argv[0] is an
    import path entry"). The process runs on; the SIGINT is lost before any code of ours."""
    return "KeyboardInterrupt" in err and (
        "Exception ignored in" in err
        or "Failed checking if argv[0] is an import path entry" in err)


def _communicate(p: subprocess.Popen, timeout: float) -> tuple[str, bool]:
    """stderr of ``p`` once it ended, and False; or True if it still ran after
    ``timeout`` s or the interpreter dropped the KeyboardInterrupt (then it is killed)."""
    end = time.monotonic() + timeout
    while True:
        try:
            return p.communicate(timeout=0.2)[1], False
        except subprocess.TimeoutExpired as exc:
            partial = exc.stderr.decode(errors="replace") if exc.stderr else ""
            if _dropped_by_the_interpreter(partial) or time.monotonic() > end:
                p.kill()
                return p.communicate()[1], True


@pytest.mark.ros
@pytest.mark.parametrize("exe", list(TRIGGERS))
def test_sigint_in_the_first_60_ms_is_no_traceback_of_the_package_and_never_lost(
        ros_domain, sigint_not_ignored, tmp_path, exe) -> None:
    """The real executable, SIGINT 0, 3, ..., 60 ms after Popen. Each process ends at
    once: exit 0 (the stop handlers had it), or, in the interpreter's own start-up, killed
    by the signal (before Python's handler) or exit 1 with the interpreter's traceback;
    there the interpreter may also drop it (see _dropped_by_the_interpreter). No
    traceback from beyond the entry module. (Before: tracebacks from node_process's
    imports, and for body_node from its node module's and rclpy's.)"""
    script = str(console_script(exe, tmp_path))
    outcomes = []
    # then later, until one SIGINT has come after the handlers (a busy machine starts
    # the interpreter later than 60 ms): the window is covered whatever the load
    later = (90, 140, 220, 350, 600, 1000, 2000)
    for delay_ms in (*range(0, 61, 3), *later):
        if delay_ms > 60 and 0 in outcomes:
            break
        p = subprocess.Popen([script, *ARGS.get(exe, ())], stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
        time.sleep(delay_ms / 1000)
        p.send_signal(signal.SIGINT)
        err, running = _communicate(p, timeout=20)
        assert not _beyond_the_entry_module(err, script), (delay_ms, err)
        if running:
            assert _dropped_by_the_interpreter(err), \
                f"{exe} still running 20 s after a SIGINT at {delay_ms} ms: {err}"
            continue
        assert p.returncode in (0, -signal.SIGINT) or (
            p.returncode == 1 and "KeyboardInterrupt" in err), (delay_ms, p.returncode, err)
        outcomes.append(p.returncode)
    assert 0 in outcomes, "no SIGINT arrived after the handlers: the test proves nothing"


@pytest.mark.ros
@pytest.mark.parametrize("delay_s", [0.0, 0.1])
def test_body_node_sigint_while_importing_rclpy_is_a_clean_exit(
        ros_domain, sigint_not_ignored, tmp_path, delay_s) -> None:
    """body_node, SIGINT once librcl is mapped (rclpy is being imported): exit 0 without
    a traceback (before: the KeyboardInterrupt traceback; body_node entered its node
    module, which imports NumPy and MuJoCo, and rclpy before any handler)."""
    returncode, out = sigint_while_importing_rclpy(
        [str(console_script("body_node", tmp_path))], delay_s)
    assert returncode == 0, out
    assert "Traceback" not in out and "KeyboardInterrupt" not in out, out
