"""Stamped commands (muscle_commands) a muscle_node rejects whole, the reasons it sends on
muscle_commands/rejected, and protocol_player failing on them (real rclpy entities)."""

from __future__ import annotations

import subprocess
import time

import pytest
from conftest import import_ros, installed_executable

pytestmark = pytest.mark.ros


def _muscle(context, muscles, **params):
    import_ros()
    from rclpy.parameter import Parameter

    from xbridge_ros.ros.muscle_node import MuscleNode
    params = {"muscles": muscles, "per_muscle_topics": False, **params}
    return MuscleNode(context=context,
                      parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def _wait(cond, timeout_s: float = 10.0) -> bool:
    end = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < end:
        time.sleep(0.02)
    return cond()


def test_malformed_stamped_messages_are_rejected_whole_and_said_why(ros_context,
                                                                     spinner) -> None:
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    muscles = [f"m{i}" for i in range(40)]
    node = _muscle(ros_context, muscles)
    probe = Node("stamped_reject_probe", context=ros_context)
    pub = probe.create_publisher(JointState, "/muscle_commands", 10)
    reasons: list[str] = []
    probe.create_subscription(String, "/muscle_commands/rejected",
                              lambda m: reasons.append(m.data), 10)
    spinner.add(node, probe)
    try:
        assert _wait(lambda: pub.get_subscription_count() > 0 and node.count_subscribers(
            "/muscle_commands/rejected") > 0)
        held: list = []  # the samples that reached the loop's timed queue
        timed = node.loop.timed
        add = timed.add
        timed.add = lambda *a: (held.append(a), add(*a))

        def send(names, positions):
            msg = JointState(name=names, position=positions)
            msg.header.stamp.sec = 1
            pub.publish(msg)

        send(["m0/activation"], [0.5, 0.7])  # more positions than names
        send(["m0/activation", "m0/activation"], [0.5, 0.6])  # a name twice
        send(["m1/activation", "zz/activation"], [0.5, 0.5])  # unknown name
        send(["m2/activation"], [])  # fewer positions than names
        assert _wait(lambda: len(reasons) == 4), reasons
        assert "1 names but 2 positions" in reasons[0]
        assert "'m0/activation' given more than once" in reasons[1]
        assert "unknown command 'zz/activation'" in reasons[2]
        # a few names and the count, not all 40 muscles' commands
        assert "(known: m0/activation, m0/length_cmd, m1/activation" in reasons[2]
        assert f"({2 * len(muscles)} in all)" in reasons[2] and "m39/" not in reasons[2]
        assert len(reasons[2]) < 300
        assert "1 names but 0 positions" in reasons[3]
        assert node.rejected_commands == 4
        assert len(held) == 0  # nothing of any of them applied
        send(["m3/activation", "m4/activation"], [0.25, 0.5])  # a good one
        time.sleep(0.3)
        assert node.rejected_commands == 4 and len(reasons) == 4 and len(held) == 2
    finally:
        node.close()
        spinner.executor.remove_node(node)
        spinner.executor.remove_node(probe)
        node.destroy_node()
        probe.destroy_node()


def test_the_array_warning_names_a_few_muscles(ros_context) -> None:
    node = _muscle(ros_context, [f"m{i}" for i in range(50)])
    try:
        warned: list[str] = []
        node._array_cmds._warn["activations"].report = warned.append
        assert not node._array_cmds.apply("activations", "activation", [0.5])
        assert "1 values for 50 muscles (m0, m1, m2, m3, m4, ... (50 in all))" in warned[0]
    finally:
        node.close()
        node.destroy_node()


def test_the_player_fails_when_the_muscle_rejects_its_stamped_commands(
        ros_context, spinner) -> None:
    node = _muscle(ros_context, ["arm"])
    spinner.add(node)
    exe = installed_executable("protocol_player")

    def play(muscle: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [exe, "--ros-args", "-p", "protocol:=demo", "-p", "quick:=true",
             "-p", "rate_factor:=10.0", "-p", "stamped_lead_s:=0.05",
             "-p", f"stamped_muscle:={muscle}", "-p", "start_delay_s:=0.0",
             "-p", "ack_timeout_s:=2.0"], capture_output=True, text=True, timeout=60)

    try:
        bad = play("zz")
        assert bad.returncode == 1, bad.stderr
        assert "error: the muscle rejected" in bad.stderr
        assert "unknown command 'zz/activation'" in bad.stderr
        assert bad.stderr.count("\n") < 20  # lines, not a traceback or a flood
        good = play("arm")
        assert good.returncode == 0, good.stderr
        assert "rejected=0" in good.stderr and "error" not in good.stderr
    finally:
        node.close()
        spinner.executor.remove_node(node)
        node.destroy_node()
