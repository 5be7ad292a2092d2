"""protocol_player plays rosbag2 bags the MCAP reader cannot take: sqlite3 storage and
``--compression-mode message`` (test bags written with rosbags' own writer)."""

from __future__ import annotations

import sys
import time

import pytest

from xbridge_ros.ros.protocol_player import PlayerError, schedule_from_mcap

rosbags = pytest.importorskip("rosbags")

#: (log time ns, topic, value) of every test bag
MESSAGES = [(10**9 + k * 10**6, "/arm/activation", 0.1 * k) for k in range(20)] + [
    (10**9 + 3 * 10**6, "/arm/length_cmd", 1200.0),
    (10**9 + 3 * 10**6, "/arm/force", 5.0),  # not a command channel: ends the schedule
    (10**9 + 25 * 10**6, "/arm/force", 6.0)]


def _bag(path, storage: str, message_compression: bool):
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.writer import CompressionFormat, CompressionMode, StoragePlugin
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    f64 = ts.types["std_msgs/msg/Float64"]
    w = Writer(path, version=8, storage_plugin={"mcap": StoragePlugin.MCAP,
                                                "sqlite3": StoragePlugin.SQLITE3}[storage])
    if message_compression:
        w.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    w.open()
    conns = {}
    for t_ns, topic, value in sorted(MESSAGES):
        if topic not in conns:
            conns[topic] = w.add_connection(topic, "std_msgs/msg/Float64", typestore=ts)
        w.write(conns[topic], t_ns, ts.serialize_cdr(f64(data=value), "std_msgs/msg/Float64"))
    w.close()
    return path


@pytest.fixture
def plain(tmp_path):
    """The schedule of the bag stored as plain MCAP (read by the project's MCAP reader)."""
    return schedule_from_mcap(_bag(tmp_path / "plain", "mcap", False))


@pytest.mark.parametrize(("storage", "compressed"), [("mcap", True), ("sqlite3", False),
                                                     ("sqlite3", True)])
def test_sqlite3_and_message_compressed_bags_play_as_their_plain_twin(
        tmp_path, plain, storage, compressed) -> None:
    bag = _bag(tmp_path / "bag", storage, compressed)
    got = schedule_from_mcap(bag)
    assert got.messages == plain.messages and len(got) == 21
    assert got.duration_s == pytest.approx(plain.duration_s, abs=1e-12) \
        and plain.duration_s == pytest.approx(0.025)
    assert got.channels == {"activation": "/arm/activation", "length_cmd": "/arm/length_cmd"}
    if storage == "sqlite3":  # the .db3 file names its bag too
        db3 = next(bag.glob("*.db3"))
        assert schedule_from_mcap(db3).messages == plain.messages


def test_channel_errors_of_a_sqlite3_bag_are_one_line(tmp_path) -> None:
    bag = _bag(tmp_path / "bag", "sqlite3", False)
    with pytest.raises(PlayerError, match=r"has no channel '/nope' \(channels: /arm/"):
        schedule_from_mcap(bag, activation_channel="/nope")
    with pytest.raises(PlayerError, match="has type std_msgs/msg/Float64|both map"):
        schedule_from_mcap(bag, activation_channel="/arm/force", length_cmd_channel="/arm/force")


def test_a_damaged_sqlite3_bag_is_one_line(tmp_path) -> None:
    bag = _bag(tmp_path / "bag", "sqlite3", False)
    db3 = next(bag.glob("*.db3"))
    db3.write_bytes(b"not a database" * 100)
    with pytest.raises(PlayerError) as err:
        schedule_from_mcap(bag)
    assert "\n" not in str(err.value) and str(bag) in str(err.value)


def test_without_rosbags_the_player_says_what_to_install(tmp_path, monkeypatch) -> None:
    bag = _bag(tmp_path / "bag", "sqlite3", False)
    monkeypatch.setitem(sys.modules, "rosbags.rosbag2", None)
    with pytest.raises(PlayerError, match="needs the Python package rosbags"):
        schedule_from_mcap(bag)


@pytest.mark.ros
def test_the_player_node_plays_a_message_compressed_bag(tmp_path, ros_context,
                                                        spinner) -> None:
    from conftest import import_ros
    import_ros()
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    from xbridge_ros.ros.protocol_player import ProtocolPlayer

    bag = _bag(tmp_path / "bag", "mcap", True)
    player = ProtocolPlayer(context=ros_context, namespace="/arm", parameter_overrides=[
        Parameter("mcap_path", value=str(bag)), Parameter("start_delay_s", value=0.0)])
    probe = Node("bag_probe", context=ros_context)
    got: list[float] = []
    probe.create_subscription(Float64, "/arm/activation", lambda m: got.append(m.data), 100)
    probe.create_subscription(Float64, "/arm/length_cmd", lambda m: got.append(-m.data), 100)
    spinner.add(player.node, probe)
    try:
        end = time.monotonic() + 20
        while not player.done and time.monotonic() < end:
            time.sleep(0.02)
        time.sleep(0.3)
        assert player.done and sorted(got) == sorted(
            [v if topic.endswith("activation") else -v for _, topic, v in MESSAGES
             if not topic.endswith("force")])
    finally:
        spinner.executor.remove_node(player.node)
        spinner.executor.remove_node(probe)
        player.destroy()
        probe.destroy_node()
