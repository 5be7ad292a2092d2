"""muscle_node's set-up steps one at a time (ros/muscle_setup.py): parameters -> loop
-> QoS, and the summary text of ros/muscle_summary.py, each without a MuscleNode."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
from conftest import import_ros

from xbridge_ros.ros.muscle_summary import jitter_p99_us, recording_summary, tick_summary


def _defaults() -> dict:
    import_ros()
    from xbridge_ros.ros.muscle_parameters import MUSCLE_PARAMETERS

    return {name: spec.default for name, spec in MUSCLE_PARAMETERS.items()}


def test_check_parameters_resolves_and_refuses_without_a_node() -> None:
    v = _defaults()
    from xbridge_ros.ros.muscle_setup import NodeStartupError, check_parameters

    assert check_parameters(v, sim_time=False) == ("events", "thread")
    assert check_parameters(v, sim_time=True) == ("single_threaded", "timer")
    assert check_parameters({**v, "tick_source": "timer", "executor": "single_threaded"},
                            sim_time=False) == ("single_threaded", "timer")
    warnings: list[str] = []
    check_parameters({**v, "tick_thread_priority": 50}, sim_time=True, warn=warnings.append)
    assert warnings and "tick_thread_priority applies to the tick thread only" in warnings[0]
    for bad, reason in (({"executor": "many"}, "executor='many' must be one of auto"),
                        ({"qos_reliability": "sometimes"}, "qos_reliability='sometimes'"),
                        ({"step_mode": "leap"}, "step_mode='leap' must be one of tick, cosim"),
                        ({"tick_source": "sun"}, "tick_source='sun'")):
        with pytest.raises(NodeStartupError, match=reason):
            check_parameters({**v, **bad}, sim_time=False)
    with pytest.raises(NodeStartupError, match="ticks on the wall clock only"):
        check_parameters({**v, "tick_source": "thread"}, sim_time=True)


def test_read_parameters_declares_and_checks_but_builds_nothing(ros_context) -> None:
    import_ros()
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from xbridge_ros.ros.muscle_setup import NodeStartupError, read_parameters

    overrides = {"muscles": ["a", "b"], "a.initial_length_nm": 1100.0, "dt_s": 0.002,
                 "use_sim_time": True}
    node = Node("setup_probe", context=ros_context, parameter_overrides=[
        Parameter(k, value=x) for k, x in overrides.items()])
    try:
        p = read_parameters(node)
        assert p.sim_time and (p.executor_kind, p.tick_source) == ("single_threaded", "timer")
        assert p.values["dt_s"] == 0.002 and list(p.values["muscles"]) == ["a", "b"]
        assert p.per_muscle["a"]["initial_length_nm"] == 1100.0
        assert p.per_muscle["b"]["initial_length_nm"] == p.values["initial_length_nm"]
        assert node.has_parameter("b.initial_length_nm")
        # no loop, no entities: only rclpy's own publishers
        topics = {pub.topic_name for pub in node.publishers}
        assert not any(t.endswith(("force", "hs_length", "muscle_states")) for t in topics)
    finally:
        node.destroy_node()
    bad = Node("setup_probe_bad", context=ros_context, parameter_overrides=[
        Parameter("muscles", value=["a", "a"])])
    try:
        with pytest.raises(NodeStartupError):
            read_parameters(bad)
    finally:
        bad.destroy_node()


def test_build_node_loop_from_values_alone() -> None:
    v = _defaults()
    from xbridge_ros.ros.muscle_setup import (
        NodeParameters,
        NodeStartupError,
        build_node_loop,
        node_qos,
        timed_commands,
    )

    v.update(dt_s=0.002, publish_rate_hz=500.0, initial_length_nm=1150.0)
    loop = build_node_loop(NodeParameters(v, {}, False, "events", "thread"))
    assert len(loop.muscles) == 1 and not loop.muscles[0].name and loop.dt_s == 0.002
    assert loop.config.initial_hs_length_nm == 1150.0 and loop.ticks == 0
    two = {name: {**v, "initial_length_nm": L} for name, L in (("a", 1100.0), ("b", 1200.0))}
    loop = build_node_loop(NodeParameters({**v, "muscles": ["a", "b"]}, two, True,
                                          "single_threaded", "timer"))
    assert [m.name for m in loop.muscles] == ["a", "b"]
    assert [m.config.initial_hs_length_nm for m in loop.muscles] == [1100.0, 1200.0]
    with pytest.raises(NodeStartupError, match="mode='velocity'"):
        build_node_loop(NodeParameters({**v, "mode": "velocity"}, {}, False, "events",
                                       "thread"))
    qos, cmd_qos = node_qos({**v, "qos_depth": 3, "qos_command_depth": 7})
    assert (qos.depth, cmd_qos.depth) == (3, 7)
    with pytest.raises(NodeStartupError, match="qos_command_reliability='maybe'"):
        node_qos({**v, "qos_command_reliability": "maybe"})
    assert timed_commands(v) is not None
    with pytest.raises(NodeStartupError, match="timed_command_interpolation"):
        timed_commands({**v, "timed_command_interpolation": "cubic"})


def test_summary_text_from_tick_statistics() -> None:
    period = 1_000_000
    iv = [1_000_000, 1_001_000, 999_000, 1_004_000]
    assert jitter_p99_us(iv, period) == 4.0
    assert jitter_p99_us(iv, period, last=3) == 4.0 and jitter_p99_us(iv[:3], period) == 1.0
    assert math.isnan(jitter_p99_us([], period))
    sched = SimpleNamespace(steps_total=12, skipped_total=1, clock_jumps_back=0)
    line = tick_summary(iv, [50_000, 70_000], period, sched, ticks=5, max_steps_per_tick=3,
                        rejected_commands=2, lost_commands=0, recording={"state": "off"})
    assert line.startswith("summary: ticks=5 steps=12 skipped_steps=1 max_steps_per_tick=3 ")
    assert "tick_interval_us_median=1000.5 " in line and "tick_interval_us_max=1004.0" in line
    assert "tick_jitter_us_p99=4.0 " in line and "tick_work_us_median=70.0" in line
    assert "recording_dropped" not in line
    empty = tick_summary([], [], period, sched, ticks=0, max_steps_per_tick=0,
                         rejected_commands=0, lost_commands=0, recording={})
    assert "tick_interval_us_median=nan" in empty and "tick_interval_us_max=nan" in empty
    assert recording_summary({"dropped_ticks": 2, "dropped_messages": 0}) == \
        " recording_dropped_ticks=2 recording_dropped_messages=0"


def test_the_moved_names_are_importable_where_they_were() -> None:
    import_ros()
    from xbridge_ros.ros import (
        muscle_node,
        muscle_process,
        muscle_setup,
        muscle_summary,
        player_schedule,
        protocol_player,
    )

    assert muscle_node.NodeStartupError is muscle_setup.NodeStartupError
    for name in ("STOP_POLL_S", "CLOSE_TIMEOUT_S", "SWITCH_INTERVAL_S", "STARTUP_STOP",
                 "make_executor"):
        assert getattr(muscle_node, name) is getattr(muscle_process, name)
    assert muscle_node.jitter_p99_us is muscle_summary.jitter_p99_us
    for name in ("MuscleNode", "MuscleRecorder", "PARAMETERS", "NODE_NAME", "main",
                 "WARN_INTERVAL_S", "SUBSCRIBER_RECOUNT_TICKS"):
        assert hasattr(muscle_node, name), name
    for name in player_schedule.__all__:
        assert getattr(protocol_player, name) is getattr(player_schedule, name), name
    assert set(player_schedule.__all__) < set(protocol_player.__all__)
    for name in ("ProtocolPlayer", "PARAMETERS", "NODE_NAME", "REJECTION_SETTLE_S", "main"):
        assert hasattr(protocol_player, name), name
