"""protocol_player's stamped mode: JointState muscle_commands sent ahead of their stamps."""

from __future__ import annotations

import time

import pytest
from conftest import import_ros

pytestmark = pytest.mark.ros


def test_stamped_player_sends_each_command_its_lead_before_its_stamp(ros_context,
                                                                     spinner) -> None:
    import_ros()
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from xbridge_ros.ros.protocol_player import ProtocolPlayer, schedule_from_protocol

    lead = 0.2
    sched = schedule_from_protocol("demo", quick=True)
    player = ProtocolPlayer(context=ros_context, parameter_overrides=[
        Parameter("protocol", value="demo"), Parameter("quick", value=True),
        Parameter("stamped_lead_s", value=lead), Parameter("stamped_muscle", value="arm"),
        Parameter("start_delay_s", value=0.0), Parameter("rate_factor", value=4.0),
        Parameter("qos_depth", value=5000)])  # a slow probe (busy machine) loses nothing
    sent: list[tuple[int, int]] = []  # (wall time at publish, stamp), ns
    publish = player._stamped_pub.publish

    def timed_publish(msg) -> None:
        sent.append((time.time_ns(), msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec))
        publish(msg)

    player._stamped_pub.publish = timed_publish
    probe = Node("stamped_probe", context=ros_context)
    got: list = []
    probe.create_subscription(JointState, "muscle_commands",
                              lambda m: got.append((time.time_ns(), m)), 5000)
    spinner.add(player.node, probe)
    end = time.monotonic() + 60
    while not (player.done and len(got) >= len(sched.messages)) and time.monotonic() < end:
        time.sleep(0.05)
    assert player.done and len(got) == len(sched.messages)
    names = {m.name[0] for _, m in got}
    assert names == {"arm/activation", "arm/length_cmd"}
    leads = sorted((s - t) / 1e9 for t, s in sent)
    # never sent earlier than lead_s ahead of its stamp (1 ms of timer granularity); a
    # late timer (a busy machine) shortens a lead, so only the median is held to it
    assert leads[-1] <= lead + 1e-3
    assert leads[len(leads) // 2] > 0.5 * lead
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in got]
    offsets = [(s - stamps[0]) / 1e9 * 4.0 for s in stamps]  # source time (rate factor 4)
    want = [msg.t_s - sched.messages[0].t_s for msg in sched.messages]
    assert offsets == pytest.approx(want, abs=2e-9 * 4)  # stamps are the schedule, exactly
    assert [m.position[0] for _, m in got] == pytest.approx(list(player.payloads))
    spinner.executor.remove_node(player.node)
    spinner.executor.remove_node(probe)
    player.destroy()
    probe.destroy_node()
