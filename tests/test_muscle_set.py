"""Several muscles in one muscle_node: per-muscle parameters and topics, stamped
JointState outputs, array commands, one-muscle reset, bad input (real rclpy entities)."""

from __future__ import annotations

import time

import pytest
from conftest import SimTimeProbe, import_ros

from xbridge_ros.runtime.muscle_config import build_loop

DT = 0.001
MUSCLES = ["a", "b", "c"]
PER_MUSCLE = {"a.initial_length_nm": 1100.0, "b.cross_section_area_m2": 1e-4,
              "c.mode": "force"}


def _node(context, **extra):
    import_ros()
    from rclpy.parameter import Parameter

    from xbridge_ros.ros.muscle_node import MuscleNode
    params = {"use_sim_time": True, "dt_s": DT, "publish_rate_hz": 1.0 / DT,
              "muscles": MUSCLES, **PER_MUSCLE, **extra}
    return MuscleNode(context=context, namespace="/limb",
                      parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def _offline():
    from xbridge_ros.ros.muscle_parameters import MUSCLE_PARAMETERS
    v = {k: s.default for k, s in MUSCLE_PARAMETERS.items()}
    v.update(dt_s=DT, publish_rate_hz=1.0 / DT, muscles=MUSCLES)
    muscles = {}
    for m in MUSCLES:
        mv = dict(v)
        mv.update({k.split(".", 1)[1]: val for k, val in PER_MUSCLE.items()
                   if k.startswith(m + ".")})
        muscles[m] = mv
    return build_loop(v, sim_time=True, muscles=muscles)


@pytest.mark.ros
def test_three_muscles_in_one_node_match_the_offline_loop_with_stamped_states(
        ros_context, spinner) -> None:
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    node = _node(ros_context)
    loop = node.loop
    assert [m.name for m in loop.muscles] == MUSCLES and loop.state_kind == "muscle_set"
    probe = SimTimeProbe(ros_context, "/limb", ("c/force_cmd",),
                         ("a/force", "b/force", "c/force", "c/hs_length"), name="set_probe",
                         command_settle_s=0.03)
    states: list = []
    probe.node.create_subscription(JointState, "/limb/muscle_states", states.append, 100)
    activity: list = []
    probe.node.create_subscription(JointState, "/limb/muscle_activity", activity.append, 100)
    arrays = probe.node.create_publisher(Float64MultiArray, "/limb/activations", 10)
    from diagnostic_msgs.msg import DiagnosticArray
    diags: list = []
    probe.node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    t = probe.start(spinner, node, 100 * 10**9, pause_s=0.03)
    end = time.monotonic() + 5
    while arrays.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.02)
    arrays.publish(Float64MultiArray(data=[1.0, 0.5, 1.0]))
    probe.command(**{"c/force_cmd": 4e4})
    arrays.publish(Float64MultiArray(data=[1.0, 0.5]))  # wrong length: rejected whole
    arrays.publish(Float64MultiArray(data=[1.0, float("nan"), 1.0]))  # NaN: rejected whole
    time.sleep(0.05)
    assert node.rejected_commands == 2
    assert [m.commands.values["activation"] for m in loop.muscles] == [1.0, 0.5, 1.0]

    off = _offline()
    off.tick(lambda: 100 * 10**9)
    for m, a in zip(off.muscles, (1.0, 0.5, 1.0)):
        m.commands.set("activation", a)
    off.muscles[2].commands.set("force_cmd", 4e4)
    for k in range(1, 31):
        got = probe.tick(t + k * 3 * 10**6)  # 3 steps per tick
        want = off.tick(lambda k=k: t + k * 3 * 10**6).values
        assert got["a/force"] == want[0][0] and got["b/force"] == want[1][0]
        assert got["c/force"] == want[2][0] and got["c/hs_length"] == want[2][3]
    time.sleep(0.1)
    last = states[-1]
    assert list(last.name) == MUSCLES
    assert last.header.stamp.sec * 10**9 + last.header.stamp.nanosec == t + 30 * 3 * 10**6
    assert last.position[0] == pytest.approx(want[0][3] * 1e-9, rel=1e-12)  # fibre length, m
    assert list(last.effort) == [want[0][0], want[1][0], want[2][0]]
    assert last.velocity[2] < 0  # c shortens against its load
    names = list(activity[-1].name)
    assert names[:2] == ["a/bound_fraction", "a/slack"] and len(names) == 6
    assert activity[-1].position[0] == want[0][1]
    end = time.monotonic() + 3  # /diagnostics, once a second
    while not diags and time.monotonic() < end:
        time.sleep(0.05)
    status = {s.name: s for s in diags[-1].status}
    loop_status = status["/limb/muscle: muscle loop"]
    values = {kv.key: kv.value for kv in loop_status.values}
    assert values["rejected_commands"] == "2" and values["recording"] == "off"
    assert int(values["ticks"]) >= 30 and "steps" in values and "tick_jitter_p99_us" in values
    assert {"/limb/muscle: muscle a", "/limb/muscle: muscle c"} <= set(status)
    held = {kv.key: kv.value for kv in status["/limb/muscle: muscle c"].values}
    assert held["held_force_cmd"] == "40000" and held["mode"] == "force"
    node.close()
    spinner.executor.remove_node(node)
    spinner.executor.remove_node(probe.node)
    node.destroy_node()
    probe.node.destroy_node()


@pytest.mark.ros
@pytest.mark.parametrize("extra, message", [
    ({"muscles": ["a", "a"]}, "'a' is given twice"),
    ({"muscles": ["a", "2b"]}, "'2b' is not a valid muscle name"),
    ({"b.initial_activation": 2.0}, "parameter b.initial_activation"),
    ({"c.mode": "spring"}, "muscle c: parameter mode='spring'"),
])
def test_bad_muscle_set_parameters_fail_with_one_line_naming_the_muscle(
        ros_context, extra, message) -> None:
    from xbridge_ros.ros.muscle_node import NodeStartupError
    with pytest.raises(NodeStartupError, match=message.replace("(", r"\(").replace(")", r"\)")):
        _node(ros_context, **extra)


@pytest.mark.ros
def test_sim_time_without_clock_warns_that_the_node_waits(ros_domain) -> None:
    import subprocess

    from conftest import installed_executable
    proc = subprocess.Popen([installed_executable("muscle_node"), "--ros-args", "-p",
                             "use_sim_time:=true", "-p", "dt:=0.001"],
                            stderr=subprocess.PIPE, text=True)
    lines, end = [], time.monotonic() + 20
    try:
        while time.monotonic() < end:
            line = proc.stderr.readline()
            lines.append(line)
            if "no /clock has arrived" in line:
                break
    finally:
        proc.terminate()
        proc.communicate(timeout=10)
    text = "".join(lines)
    assert "ignoring unknown parameter(s) dt" in text  # the typo for dt_s is named
    assert "no /clock has arrived" in text


@pytest.mark.ros
def test_a_recorded_muscle_set_replays_bit_identically(ros_context, spinner, tmp_path,
                                                       capsys) -> None:
    from xbridge_ros.cli.main import main as xbridge
    from xbridge_ros.replay import replay_file, verify

    run = tmp_path / "set.mcap"
    node = _node(ros_context, record_path=str(run), **{"c.spindle_enabled": True,
                                                        "c.spindle_settle_s": 0.0})
    probe = SimTimeProbe(ros_context, "/limb", ("a/activation", "b/activation",
                                                "c/activation", "c/force_cmd", "a/length_cmd"),
                         ("a/force", "c/spindle/ia_rate"), name="rec_probe",
                         command_settle_s=0.03)
    t = probe.start(spinner, node, 50 * 10**9, pause_s=0.03)
    probe.command(**{"a/activation": 1.0, "b/activation": 0.3, "c/activation": 1.0,
                     "c/force_cmd": 3e4})
    for k in range(1, 21):
        if k == 10:
            probe.command(**{"a/length_cmd": 1120.0})
        probe.tick(t + k * 2 * 10**6)
    node.close()
    spinner.executor.remove_node(node)
    node.destroy_node()
    rec, info, result = replay_file(run, verify_outputs=True)
    assert [m.name for m in info.muscles] == MUSCLES and result.n_ticks == 20
    devs, _ = verify(rec, info, result)
    assert len(devs) == 4 * 3 + 2 and all(d.mismatches == 0 for d in devs), devs
    assert xbridge(["replay", str(run), "--verify", "--out", str(tmp_path / "o.csv")]) == 0
    header = (tmp_path / "o.csv").read_text().splitlines()[0]
    assert "c.spindle/ia_rate" in header and "b.force" in header
