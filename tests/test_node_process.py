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

    from xbridge_ros.node_process import _SignalWaker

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
