"""Hardening of muscle_node (issue 17): a runtime rate change takes effect at once; a full
disk stops the recording, not the node.

Real rclpy nodes (in-process on a private Context and DDS domain, or the installed
executable), see conftest.py.
"""

from __future__ import annotations

import threading
import time

import pytest


class _TickTimes:
    """A node recorder hook that notes the monotonic time of every tick's outputs."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.times: list[float] = []
        self.steps = 0

    def on_command(self, *args) -> None:
        pass

    def on_tick_applied(self, record) -> None:
        self.steps += record.n_steps

    def on_outputs(self, t_ns, outputs) -> None:
        with self.cond:
            self.times.append(time.monotonic())
            self.cond.notify_all()

    def close(self) -> None:
        pass

    def count(self) -> int:
        with self.cond:
            return len(self.times)


@pytest.mark.ros
def test_raising_publish_rate_takes_effect_at_once_without_skipping(ros_context,
                                                                    spinner) -> None:
    """publish_rate_hz 0.1 -> 1000 at runtime: the next output comes within a few new
    periods (before the fix: after the rest of the old 10 s period), the node then ticks at
    1 kHz and no step is skipped, so model time keeps up with the clock."""
    from rclpy.parameter import Parameter

    from xbridge_ros.ros.muscle_node import MuscleNode

    node = MuscleNode(context=ros_context, parameter_overrides=[
        Parameter("dt_s", value=0.001), Parameter("publish_rate_hz", value=200.0),
        Parameter("tick_source", value="thread")])
    hook = _TickTimes()
    node.add_recorder(hook)
    spinner.add(node)
    try:
        end = time.monotonic() + 5
        while hook.count() < 20:
            assert time.monotonic() < end, "no ticks"
            time.sleep(0.01)
        assert node.set_parameters([Parameter("publish_rate_hz", value=0.1)])[0].successful
        time.sleep(0.4)
        n = hook.count()
        changed = time.monotonic()
        assert node.set_parameters([Parameter("publish_rate_hz", value=1000.0)])[0].successful
        with hook.cond:
            assert hook.cond.wait_for(lambda: len(hook.times) >= n + 300, timeout=5.0), \
                f"output stalled: {len(hook.times) - n} ticks in 5 s after the rate change"
            first = hook.times[n] - changed
        print(f"first output {first * 1e3:.1f} ms after publish_rate_hz 0.1 -> 1000")
        assert first < 0.25
        assert node.skipped_steps == 0
        # no lasting lag: every step due on the clock has run (the tick thread keeps up)
        sched = node.loop.scheduler
        with node.lock:
            due = sched.target_steps(node.get_clock().now().nanoseconds)
            assert due - sched.consumed <= 20
    finally:
        node.close()
        spinner.executor.remove_node(node)
        node.destroy_node()
