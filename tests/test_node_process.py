"""The process shell's signal waker: a signal ends a long blocking spin at once."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest
from conftest import import_ros


@pytest.mark.ros
@pytest.mark.parametrize("kind", ["single_threaded", "events"])
def test_a_signal_wakes_a_long_spin_once(ros_context, kind) -> None:
    import_ros("rclpy")
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    from xbridge_ros.ros.node_process import _SignalWaker

    make = EventsExecutor if kind == "events" else SingleThreadedExecutor
    executor = make(context=ros_context)
    node = Node("waker_probe", context=ros_context)
    executor.add_node(node)
    seen = []
    old = signal.signal(signal.SIGUSR1, lambda signum, frame: seen.append(signum))
    waker = _SignalWaker.start(executor)
    assert waker is not None  # pytest runs tests in the main thread
    try:
        # without the waker the signal would only be handled after the 5 s timeout
        threading.Timer(0.3, os.kill, args=(os.getpid(), signal.SIGUSR1)).start()
        t0 = time.monotonic()
        while not seen and time.monotonic() - t0 < 5.0:
            executor.spin_once(timeout_sec=5.0)
        waited = time.monotonic() - t0
    finally:
        waker.close()
        signal.signal(signal.SIGUSR1, old)
        executor.shutdown()
        node.destroy_node()
    assert seen == [signal.SIGUSR1]
    assert waited < 2.0, f"the spin only returned after {waited:.2f} s"


STUCK_SCRIPT = """
import os, signal, sys, threading, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from xbridge_ros.ros import node_process as npc
npc.TEARDOWN_TIMEOUT_S, npc.STUCK_EXIT_S = 2.0, 30.0
class Obj:
    pass
def factory():
    o = Obj()
    o.node = rclpy.create_node("stuck_probe")
    return o
threading.Timer(1.0, os.kill, args=(os.getpid(), signal.SIGINT)).start()
sys.exit(npc.run_node("stuck", factory, (), ros_node=lambda o: o.node,
                      make_executor=lambda o: SingleThreadedExecutor(),
                      destroy=lambda o: o.node.destroy_node(),
                      on_exit=lambda o: time.sleep(60)))
"""


HELD_GIL_SCRIPT = STUCK_SCRIPT.replace(
    "npc.TEARDOWN_TIMEOUT_S, npc.STUCK_EXIT_S = 2.0, 30.0",
    "npc.TEARDOWN_TIMEOUT_S, npc.STUCK_EXIT_S = 30.0, 2.0").replace(
    "on_exit=lambda o: time.sleep(60)",
    # a C call that blocks holding the GIL: no Python thread (the watchdog) can run
    "on_exit=lambda o: __import__('ctypes').PyDLL(None).sleep(60)")  # PyDLL keeps the GIL


@pytest.mark.ros
@pytest.mark.parametrize("script", ["stuck", "held_gil"])
def test_a_stuck_shutdown_dumps_the_stacks_and_exits_1(ros_domain, script) -> None:
    """on_exit hangs: the watchdog ends the process with status 1 (its recordings were
    not finished) instead of hanging; with the GIL held by a blocked C call,
    faulthandler's C-level timer dumps the stacks and exits 1."""
    import subprocess
    import sys

    import_ros("rclpy")
    t0 = time.monotonic()
    code = STUCK_SCRIPT if script == "stuck" else HELD_GIL_SCRIPT
    r = subprocess.run([sys.executable, "-c", code], capture_output=True,
                       text=True, timeout=40)
    took = time.monotonic() - t0
    assert r.returncode == 1, r.stderr
    if script == "stuck":
        assert "[stuck] error: shutdown stuck" in r.stderr
    else:
        assert "most recent call first" in r.stderr  # faulthandler's dump of the threads
        assert "<lambda>" in r.stderr  # the dumped stack shows where on_exit hangs
    assert took < 25


@pytest.mark.ros
@pytest.mark.parametrize("exe,delay_s", [("muscle_node", 0.0), ("muscle_node", 0.1),
                                         ("protocol_player", 0.0)])
def test_sigint_while_starting_up_is_one_line_not_a_traceback(ros_domain, exe,
                                                              delay_s) -> None:
    """SIGINT while rclpy is still being imported (the first ~0.5 s): exit 0 with one line
    (before: a KeyboardInterrupt traceback, or an ImportError from the interrupted rclpy C
    extension, exit 1)."""
    from conftest import installed_executable, sigint_while_importing_rclpy

    args = [installed_executable(exe), "--ros-args", "-p", "protocol:=demo"] \
        if exe == "protocol_player" else [installed_executable(exe)]
    returncode, out = sigint_while_importing_rclpy(args, delay_s)
    assert returncode == 0, out
    assert "Traceback" not in out and "KeyboardInterrupt" not in out, out


@pytest.mark.ros
@pytest.mark.parametrize("value", ["maybe", "1"])
def test_a_bad_use_sim_time_is_one_line_and_exit_2(ros_domain, value) -> None:
    import subprocess

    from conftest import installed_executable

    for exe in ("muscle_node", "protocol_player"):
        r = subprocess.run([installed_executable(exe), "--ros-args", "-p",
                            f"use_sim_time:={value}", "-p", "protocol:=demo"],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "use_sim_time" in lines[0] and "true or false" in lines[0], \
            r.stderr
