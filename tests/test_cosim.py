"""The co-simulation step (docs/cosim.md): protocol, wire format, node and client.

ROS-free: the JointState CDR decoder against the encoder, every decision of
:class:`CosimSession` (start, step, duplicate, refusals) and its steps equal to the
driver's own ``run_held`` bit for bit. With real rclpy on the test's private domain: a
muscle_node in ``step_mode:=cosim`` driven by :class:`CosimClient` (steps, a duplicate
answered again without stepping, every refusal as one line, a restarted muscle node, a
reply that never comes, with and without a node on the request topic).
"""

from __future__ import annotations

import math
import subprocess
import threading
import time

import numpy as np
import pytest

from xbridge_ros.body.muscles import crossbridge_driver, load_hopper_muscle, muscle_file
from xbridge_ros.recording.cdr import JointStateEncoder
from xbridge_ros.runtime.cosim import (
    CosimDecodeError,
    CosimRefused,
    CosimSession,
    decode_joint_state,
)

MUSCLE = load_hopper_muscle()


def hopper_loop():
    """A MuscleLoop of the hopper muscle as muscle_node builds it for the cosim step."""
    from xbridge_ros.ros.body_node import muscle_node_parameters_for
    from xbridge_ros.ros.muscle_parameters import MUSCLE_PARAMETERS
    from xbridge_ros.runtime.muscle_config import build_loop

    v = {k: s.default for k, s in MUSCLE_PARAMETERS.items()}
    v.update(muscle_node_parameters_for("cosim", MUSCLE, 1e-3, muscle_file()))
    v.pop("use_sim_time")
    return build_loop(v, sim_time=False)


# ----------------------------------------------------------------- wire format
def test_decode_reads_what_the_encoder_wrote() -> None:
    enc = JointStateEncoder(["a", "muscle/ia_rate", "xyz"], (3, 3, 0), frame_id="fr")
    data = enc.encode(12_345_678_901, [1.5, -2.0, math.pi], [0.0, 1e-300, -7.0])
    js = decode_joint_state(data)
    assert js.stamp_ns == 12_345_678_901 and js.frame_id == "fr"
    assert js.name == ("a", "muscle/ia_rate", "xyz")
    assert js.position == (1.5, -2.0, math.pi) and js.velocity == (0.0, 1e-300, -7.0)
    assert js.effort == ()
    empty = decode_joint_state(JointStateEncoder([], (0, 0, 0)).encode(0))
    assert empty.name == () and empty.position == () and empty.stamp_ns == 0


@pytest.mark.parametrize("data", [b"", b"\x00\x01\x00\x00", b"\x07\x01\x00\x00" + bytes(20),
                                  JointStateEncoder(["abc"], (1, 0, 0)).encode(5)[:-4]])
def test_decode_refuses_what_is_not_a_joint_state(data: bytes) -> None:
    with pytest.raises(CosimDecodeError):
        decode_joint_state(data)


# -------------------------------------------------------------------- protocol
def test_session_decisions_and_refusals() -> None:
    s = CosimSession(hopper_loop(), max_steps=1000)
    cmd = ("activation", "mtu_length_cmd")
    L = MUSCLE.rest_mtu_length_m
    with pytest.raises(CosimRefused, match="no session: send a start request"):
        s.decide(1_000_000, cmd, (0.1, L))
    d = s.decide(0, (), ())
    assert d.kind == "start"
    s.start(0)
    assert s.model_time_ns == 0
    assert s.decide(0, (), ()).kind == "duplicate"  # a re-sent start, nothing run yet
    with pytest.raises(CosimRefused, match="= the start time"):
        s.decide(0, cmd, (0.1, L))
    d = s.decide(1_000_000, cmd, (0.1, L))
    assert (d.kind, d.n_steps, d.commands) == ("step", 10, ((0, "activation", 0.1),
                                                            (0, "mtu_length_cmd", L)))
    with pytest.raises(CosimRefused, match="unknown command 'biceps/activation'"):
        s.decide(1_000_000, ("biceps/activation",), (0.1,))
    with pytest.raises(CosimRefused, match="activation"):
        s.decide(1_000_000, ("activation",), (1.5,))
    with pytest.raises(CosimRefused, match="activation"):
        s.decide(1_000_000, ("activation",), (math.nan,))
    with pytest.raises(CosimRefused, match="not a whole number"):
        s.decide(1_050_000, cmd, (0.1, L))
    with pytest.raises(CosimRefused, match="more than max_catchup_steps=1000"):
        s.decide(1_000_000_000, cmd, (0.1, L))
    with pytest.raises(CosimRefused, match="2 names but 1 positions"):
        s.decide(1_000_000, cmd, (0.1,))
    # run the step as the node does, then: same stamp = duplicate, earlier = out of order
    s.loop.muscles[0].commands.set("activation", 0.1)
    assert s.loop.tick(lambda: 1_000_000).steps == 10
    assert s.model_time_ns == 1_000_000
    assert s.decide(1_000_000, cmd, (0.1, L)).kind == "duplicate"
    with pytest.raises(CosimRefused, match="before the model time 1000000 ns"):
        s.decide(900_000, cmd, (0.1, L))
    assert s.decide(0, (), ()).kind == "start"  # a new start after steps: a new session
    assert s.counts == {"start": 2, "step": 1, "duplicate": 2, "refused": 9}


def test_session_steps_equal_the_driver_bit_for_bit() -> None:
    """Requests of uneven length (1, 10, 3 loop steps of model steps) give the floats of the
    offline driver run with the same held commands."""
    loop = hopper_loop()
    s = CosimSession(loop, 1000)
    s.start(5_000_000)
    drv = crossbridge_driver(MUSCLE)
    t = 5_000_000
    rng = np.random.default_rng(3)
    for n in (1, 10, 3, 10, 25):
        a = float(rng.uniform(0, 1))
        L = MUSCLE.rest_mtu_length_m * float(rng.uniform(0.97, 1.02))
        t += n * 100_000
        d = s.decide(t, ("mtu_length_cmd", "activation"), (L, a))
        assert d.n_steps == n
        for i, topic, value in d.commands:
            loop.muscles[i].commands.set(topic, value)
        res = loop.tick(lambda t=t: t)
        ref = drv.run_held(MUSCLE.dt_s, n, {"activation": a, "mtu_length_m": L})
        out = dict(zip(loop.muscles[0].output_keys, res.values[0]))
        assert out["force"] == ref["force"]
        assert out["spindle/ia_rate"] == ref["ia_rate_spikes_per_s"]


# ----------------------------------------------------------------- over ROS 2
def _muscle_node(ros_context, ns: str, **extra):
    from rclpy.parameter import Parameter

    from xbridge_ros.ros.body_node import muscle_node_parameters_for
    from xbridge_ros.ros.muscle_node import MuscleNode

    p = muscle_node_parameters_for("cosim", MUSCLE, 1e-3, muscle_file())
    p.update(extra)
    return MuscleNode(context=ros_context, namespace=ns,
                      parameter_overrides=[Parameter(k, value=v) for k, v in p.items()])


def _client(ros_context, spinner, ns: str, resend_s: float = 0.2):
    from rclpy.node import Node

    from xbridge_ros.ros.cosim import CosimClient

    node = Node("sim", namespace=ns, context=ros_context)
    client = CosimClient(node, resend_s=resend_s)
    spinner.add(node)
    return node, client


@pytest.mark.ros
def test_cosim_node_steps_duplicates_and_refusals(ros_context, spinner) -> None:
    from xbridge_ros.ros.cosim import CosimError, reply_values

    muscle = _muscle_node(ros_context, "/cs")
    spinner.add(muscle)
    _, client = _client(ros_context, spinner, "/cs")
    assert client.wait_for_server(20.0)
    rest = client.start(2_000_000_000, 30.0)
    assert rest.name == ("muscle", "muscle/bound_fraction", "muscle/slack", "muscle/ia_rate",
                         "muscle/ii_rate")
    L = MUSCLE.rest_mtu_length_m
    assert rest.stamp_ns == 2_000_000_000 and rest.position[0] == L and rest.velocity[0] == 0
    drv = crossbridge_driver(MUSCLE)
    t = 2_000_000_000
    for k in range(20):
        a, Lk = 0.05 * k, L * (1 - 0.001 * k)
        t += 1_000_000
        r = client.step(t, {"activation": a, "mtu_length_cmd": Lk}, 5.0)
        ref = drv.run_held(MUSCLE.dt_s, 10, {"activation": a, "mtu_length_m": Lk})
        v = reply_values(r)
        assert r.stamp_ns == t and v["muscle"][0] == pytest.approx(Lk, rel=1e-12)
        assert v["muscle"][2] == ref["force"]
        assert v["muscle/ia_rate"][0] == ref["ia_rate_spikes_per_s"]
        assert math.isnan(v["muscle/ia_rate"][1]) and math.isnan(v["muscle/ia_rate"][2])
    steps = muscle.loop.scheduler.steps_total
    # a duplicate (a re-sent request whose reply was lost) is answered again, nothing run
    again = client.step(t, {"activation": 0.95, "mtu_length_cmd": Lk}, 5.0)
    assert (again.stamp_ns, again.position, again.effort[0]) == (r.stamp_ns, r.position,
                                                                r.effort[0])
    assert muscle.loop.scheduler.steps_total == steps
    assert muscle.cosim.session.counts["duplicate"] == 1
    for stamp, cmd, why in [
            (t - 1_000_000, {"activation": 0.1}, "before the model time"),
            (t + 150_000, {"activation": 0.1}, "not a whole number"),
            (t + 1_000_000, {"biceps/activation": 0.1}, "unknown command 'biceps/activation'"),
            (t + 1_000_000, {"activation": 2.0}, "activation"),
            (t + 10**9, {"activation": 0.1}, "max_catchup_steps")]:
        with pytest.raises(CosimError, match=why) as info:
            client.step(stamp, cmd, 5.0)
        assert "refused the request" in str(info.value) and "/cs/muscle" in str(info.value)
        assert "\n" not in str(info.value)
    assert muscle.loop.scheduler.steps_total == steps  # nothing ran
    # the session goes on after refusals
    r = client.step(t + 1_000_000, {"activation": 0.2, "mtu_length_cmd": L}, 5.0)
    assert r.stamp_ns == t + 1_000_000
    assert "cosim: starts=1 steps=21 duplicates=1 refused=5" in muscle.cosim.summary()


@pytest.mark.ros
def test_a_lost_reply_is_recovered_by_the_resend(ros_context, spinner) -> None:
    """The node's first reply is dropped (as if lost in transport): the client re-sends the
    request, the node answers the duplicate with the same reply, without stepping again."""
    muscle = _muscle_node(ros_context, "/lost")
    spinner.add(muscle)
    _, client = _client(ros_context, spinner, "/lost", resend_s=0.1)
    assert client.wait_for_server(20.0)
    client.start(0, 30.0)
    pub = muscle.cosim._pub
    real, dropped = pub.publish, []

    def drop_first(data):
        if not dropped:
            dropped.append(data)
            return
        real(data)

    pub.publish = drop_first
    try:
        r = client.step(1_000_000, {"activation": 0.3}, 5.0)
    finally:
        pub.publish = real
    assert dropped and r.stamp_ns == 1_000_000 and client.resent >= 1
    assert muscle.loop.scheduler.steps_total == 10
    assert muscle.cosim.session.counts["duplicate"] >= 1


@pytest.mark.ros
def test_a_restarted_muscle_node_refuses_the_next_step(ros_context, spinner) -> None:
    from xbridge_ros.ros.cosim import CosimError

    muscle = _muscle_node(ros_context, "/rs")
    spinner.add(muscle)
    _, client = _client(ros_context, spinner, "/rs")
    assert client.wait_for_server(20.0)
    client.start(0, 30.0)
    client.step(1_000_000, {"activation": 0.3}, 5.0)
    spinner.executor.remove_node(muscle)
    muscle.close()
    muscle.destroy_node()
    muscle = _muscle_node(ros_context, "/rs")  # the same node again, its session lost
    spinner.add(muscle)
    assert client.wait_for_server(20.0)
    with pytest.raises(CosimError, match="no session: send a start request"):
        client.step(2_000_000, {"activation": 0.3}, 20.0)


@pytest.mark.ros
def test_a_reply_that_never_comes_times_out_naming_the_muscle_node(ros_context,
                                                                   spinner) -> None:
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from xbridge_ros.ros.cosim import CosimTimeout, cosim_qos

    mute = Node("mute_muscle", namespace="/mute", context=ros_context)
    got: list = []
    mute.create_subscription(JointState, "cosim/request", got.append, cosim_qos())
    mute.create_publisher(JointState, "cosim/reply", cosim_qos())
    spinner.add(mute)
    _, client = _client(ros_context, spinner, "/mute", resend_s=0.1)
    assert client.wait_for_server(20.0)
    t0 = time.monotonic()
    with pytest.raises(CosimTimeout) as info:
        client.start(0, 0.6)
    assert time.monotonic() - t0 < 5.0
    msg = str(info.value)
    assert "no reply from the muscle node /mute/mute_muscle within 0.6 s" in msg
    assert "\n" not in msg and len(got) >= 3  # the request was re-sent meanwhile
    # no node at all on the request topic: said so
    _, lonely = _client(ros_context, spinner, "/nobody")
    assert not lonely.wait_for_server(0.2)
    with pytest.raises(CosimTimeout, match="no node subscribes /nobody/cosim/request"):
        lonely.start(0, 0.3)


@pytest.mark.ros
def test_cosim_refuses_use_sim_time(ros_context) -> None:
    from xbridge_ros.ros.muscle_node import NodeStartupError

    with pytest.raises(NodeStartupError, match="run it without use_sim_time"):
        _muscle_node(ros_context, "/st", use_sim_time=True)


@pytest.mark.ros
def test_any_rclpy_publisher_can_drive_it(ros_context, spinner) -> None:
    """A plain rclpy JointState request (a message object, not our encoder's bytes) is
    taken, and the reply decodes with rclpy."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from xbridge_ros.ros.cosim import cosim_qos

    muscle = _muscle_node(ros_context, "/any")
    spinner.add(muscle)
    sim = Node("plain_sim", namespace="/any", context=ros_context)
    replies: list = []
    done = threading.Event()

    def on_reply(m):
        replies.append(m)
        done.set()

    pub = sim.create_publisher(JointState, "cosim/request", cosim_qos())
    sim.create_subscription(JointState, "cosim/reply", on_reply, cosim_qos())
    spinner.add(sim)
    end = time.monotonic() + 20
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.02)

    def send(t_ns, names=(), values=()):
        done.clear()
        m = JointState(name=list(names), position=list(values))
        m.header.stamp.sec, m.header.stamp.nanosec = t_ns // 10**9, t_ns % 10**9
        for _ in range(100):  # re-send until answered (the reply side may match later)
            pub.publish(m)
            if done.wait(0.2):
                return replies[-1]
        raise AssertionError("no reply")

    send(3 * 10**9)
    r = send(3 * 10**9 + 2_000_000, ["activation"], [0.5])
    assert r.header.stamp.sec == 3 and r.header.stamp.nanosec == 2_000_000
    assert list(r.name)[0] == "muscle" and len(r.position) == len(r.name) == len(r.effort)
    assert muscle.loop.scheduler.steps_total == 20


@pytest.mark.ros
def test_a_muscle_set_steps_in_one_request(ros_context, spinner) -> None:
    """A node of two muscles: one request carries both muscles' commands, one reply both
    states (names first, then the quantities), each equal to its own driver."""
    from xbridge_ros.ros.cosim import reply_values

    muscle = _muscle_node(ros_context, "/set", muscles=["flexor", "extensor"])
    spinner.add(muscle)
    _, client = _client(ros_context, spinner, "/set")
    assert client.wait_for_server(20.0)
    rest = client.start(0, 60.0)
    assert rest.name[:2] == ("flexor", "extensor")
    assert "extensor/ia_rate" in rest.name and len(rest.name) == 10
    L = MUSCLE.rest_mtu_length_m
    drivers = {"flexor": crossbridge_driver(MUSCLE), "extensor": crossbridge_driver(MUSCLE)}
    cmds = {"flexor": (0.7, L * 0.99), "extensor": (0.2, L * 1.01)}
    for k in range(1, 6):
        r = client.step(k * 3_000_000, {f"{m}/{c}": v for m, (a, Lm) in cmds.items()
                                        for c, v in (("activation", a),
                                                     ("mtu_length_cmd", Lm))}, 5.0)
        v = reply_values(r)
        for m, (a, Lm) in cmds.items():
            ref = drivers[m].run_held(MUSCLE.dt_s, 30, {"activation": a, "mtu_length_m": Lm})
            assert v[m][2] == ref["force"] and v[f"{m}/ia_rate"][0] == \
                ref["ia_rate_spikes_per_s"]
            assert v[m][0] == pytest.approx(Lm, rel=1e-12)
            assert (v[m][1] == 0.0) if k > 1 else True  # constant length: no velocity


@pytest.mark.ros
def test_a_cosim_run_records_and_replays_bit_for_bit(ros_context, spinner, tmp_path) -> None:
    """record_path in cosim mode: the recording of the requests' steps replays
    bit-identically (xbridge replay --verify), the steps logged at the model time."""
    from conftest import installed_executable

    path = tmp_path / "cosim.mcap"
    muscle = _muscle_node(ros_context, "/rec", record_path=str(path))
    spinner.add(muscle)
    _, client = _client(ros_context, spinner, "/rec")
    assert client.wait_for_server(20.0)
    client.start(10**9, 60.0)
    L = MUSCLE.rest_mtu_length_m
    for k in range(1, 41):
        client.step(10**9 + k * 1_000_000, {"activation": 0.02 * k,
                                            "mtu_length_cmd": L * (1 - 0.0005 * k)}, 5.0)
    spinner.executor.remove_node(muscle)
    muscle.close()
    muscle.destroy_node()
    p = subprocess.run([installed_executable("xbridge"), "replay", str(path), "--verify"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "bit-identical" in p.stdout + p.stderr
