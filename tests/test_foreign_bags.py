"""Other people's bags (issue 17): bags written by rosbags (as ``ros2 bag record`` would),
with service-event channels whose schema has a ``---`` line, file compression
(``compression_mode: file``), and big image topics; played by protocol_player's
:func:`schedule_from_mcap`, read by :func:`read_recording`, and simulated offline by
``xbridge simulate``."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from xbridge_ros.recording import RecordingError, read_recording
from xbridge_ros.ros.protocol_player import PlayerError, schedule_from_mcap

#: rosbag2's service-event schema (introspection, ``ros2 bag record -a``): a ``---`` line
#: that the message-definition parser refuses.
SERVICE_EVENT_MSGDEF = ("service_msgs/ServiceEventInfo info\nbool data\n---\n"
                        "bool success\nstring message\n")
T0 = 1_700_000_000_000_000_000


def _cdr_float64(v: float) -> bytes:
    import struct
    return b"\x00\x01\x00\x00" + struct.pack("<d", v)


def write_bag(path: Path, *, n_cmd: int = 50, image_bytes: int = 0, n_images: int = 0,
              service_event: bool = False, compression: str = "") -> Path:
    """A rosbag2 MCAP bag written with rosbags: /arm/activation and /arm/length_cmd
    (Float64, one each per 10 ms), optionally a /camera/image_raw Image topic and a
    service-event channel; ``compression="zstd"`` for compression_mode file."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compression == "zstd":
        w.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
    with w:
        act = w.add_connection("/arm/activation", "std_msgs/msg/Float64", typestore=store)
        length = w.add_connection("/arm/length_cmd", "std_msgs/msg/Float64", typestore=store)
        img = ev = None
        if n_images:
            img = w.add_connection("/camera/image_raw", "sensor_msgs/msg/Image",
                                   typestore=store)
            Image = store.types["sensor_msgs/msg/Image"]
            Header = store.types["std_msgs/msg/Header"]
            Time = store.types["builtin_interfaces/msg/Time"]
        if service_event:
            ev = w.add_connection("/arm/muscle/record/_service_event",
                                  "std_srvs/srv/SetBool_Event", msgdef=SERVICE_EVENT_MSGDEF,
                                  rihs01="RIHS01_" + "0" * 64)
        events = []
        for k in range(n_cmd):
            t = T0 + k * 10_000_000
            events.append((t, 0, act, _cdr_float64(min(1.0, k / 10))))
            events.append((t + 1, 1, length, _cdr_float64(1160.0 - 0.2 * k)))
        for k in range(n_images):
            t = T0 + k * n_cmd * 10_000_000 // max(1, n_images) + 5
            pixels = np.full(image_bytes, k % 251, dtype=np.uint8)
            msg = Image(header=Header(stamp=Time(sec=k, nanosec=0), frame_id="cam"),
                        height=1, width=image_bytes, encoding="mono8", is_bigendian=0,
                        step=image_bytes, data=pixels)
            events.append((t, 2, img, bytes(store.serialize_cdr(msg, "sensor_msgs/msg/Image"))))
        if ev is not None:
            events.append((T0 + 3, 3, ev, b"\x00\x01\x00\x00garbage"))
        for t, _, conn, data in sorted(events, key=lambda e: (e[0], e[1])):
            w.write(conn, t, data)
    return path


def test_a_service_event_channel_is_skipped_with_a_note_not_corrupt(tmp_path) -> None:
    bag = write_bag(tmp_path / "bag", service_event=True)
    s = schedule_from_mcap(bag)
    assert s.channels == {"activation": "/arm/activation", "length_cmd": "/arm/length_cmd"}
    assert s.count("activation") == s.count("length_cmd") == 50
    assert len(s.notes) == 1 and "/arm/muscle/record/_service_event" in s.notes[0]
    assert "cannot be parsed" in s.notes[0] and "\n" not in s.notes[0]
    rec = read_recording(bag)  # every channel asked for: still no "corrupt MCAP"
    assert "/arm/muscle/record/_service_event" in rec.skipped
    assert rec.types["/arm/muscle/record/_service_event"] == "std_srvs/srv/SetBool_Event"
    assert "/arm/muscle/record/_service_event" not in rec.messages
    with pytest.raises(PlayerError, match="has type std_srvs/srv/SetBool_Event, expected"):
        schedule_from_mcap(bag, activation_channel="/arm/muscle/record/_service_event")


def test_a_file_compressed_bag_is_read_from_its_metadata_file_list(tmp_path) -> None:
    import yaml

    bag = write_bag(tmp_path / "zbag", compression="zstd")
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["compression_mode"].lower() == "file"
    assert [p.endswith(".mcap.zstd") for p in info["relative_file_paths"]] == [True]
    assert not list(bag.glob("*.mcap"))
    s = schedule_from_mcap(bag)
    assert s.count("activation") == 50 and s.duration_s == pytest.approx(0.49 + 1e-9)
    rec = read_recording(bag)
    assert not rec.truncated and rec.values("/arm/length_cmd")[-1] == 1160.0 - 0.2 * 49
    # lz4: the same bag with its file re-compressed (rosbags writes zstd only)
    import lz4.frame
    import zstandard

    lbag = tmp_path / "lbag"
    lbag.mkdir()
    zname = info["relative_file_paths"][0]
    raw = zstandard.ZstdDecompressor().stream_reader((bag / zname).open("rb")).read()
    lname = zname.replace(".zstd", ".lz4")
    (lbag / lname).write_bytes(lz4.frame.compress(raw))
    (lbag / "metadata.yaml").write_text((bag / "metadata.yaml").read_text()
                                        .replace(zname, lname).replace("zstd", "lz4"))
    rec2 = read_recording(lbag)
    assert rec2.messages == rec.messages
    # a cut compressed file is truncated, read to its last complete chunk
    (lbag / lname).write_bytes(lz4.frame.compress(raw[: len(raw) * 2 // 3]))
    assert read_recording(lbag).truncated
    (lbag / "metadata.yaml").write_text("rosbag2_bagfile_information: [1, 2]\n")
    with pytest.raises(RecordingError, match="not a rosbag2 metadata file"):
        read_recording(lbag)


def test_only_the_played_channels_are_decoded_and_kept(tmp_path) -> None:
    """An image topic is listed, its messages neither decoded nor kept, but its log times
    still end the schedule."""
    bag = write_bag(tmp_path / "img", n_images=5, image_bytes=200_000)
    rec = read_recording(bag, topics={"/arm/activation"})
    assert set(rec.messages) == {"/arm/activation"}
    assert rec.types["/camera/image_raw"] == "sensor_msgs/msg/Image"
    last_image = T0 + 4 * 50 * 10_000_000 // 5 + 5
    assert rec.end_ns == max(last_image, T0 + 49 * 10_000_000 + 1)
    s = schedule_from_mcap(bag)
    assert s.count("activation") == 50


def test_xbridge_simulate_runs_a_foreign_bag_of_commands(tmp_path, capsys) -> None:
    """A rosbags-written bag of commands + a params file -> the outputs, without ROS; the
    same as the model stepped with the held commands at dt."""
    from xbridge_ros.cli.main import main
    from xbridge_ros.core import HalfSarcomere

    bag = write_bag(tmp_path / "bag", service_event=True)
    params = tmp_path / "p.yaml"
    params.write_text("preset: thesis\n")
    out = tmp_path / "o.csv"
    assert main(["simulate", str(bag), "--params", str(params), "-o", str(out)]) == 0
    said = capsys.readouterr()
    assert "not decoding channel '/arm/muscle/record/_service_event'" in said.err
    assert "dt = 0.001 s" in said.out
    import csv
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 491  # 0.49 s + 1 ns of commands at dt 1 ms
    hs = HalfSarcomere("thesis", initial_length_nm=1160.0)
    for k, row in enumerate(rows):
        j = (k * 1_000_000 + 500_000) // 10_000_000  # the command held at mid-step
        r = hs.step(0.001, min(1.0, j / 10), 1160.0 - 0.2 * j)
        assert float(row["force"]) == r.force and float(row["cmd_length"]) == 1160.0 - 0.2 * j
    assert main(["simulate", str(bag), "--dt", "0", "-o", str(out)]) == 2
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(bytes(range(256)))
    assert main(["simulate", str(junk), "-o", str(out)]) == 2
    assert "not an MCAP file" in capsys.readouterr().err


@pytest.mark.ros
def test_wait_for_nodes_waits_for_the_named_node_not_any_subscriber(ros_context,
                                                                    spinner) -> None:
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    from xbridge_ros.ros.protocol_player import ProtocolPlayer, Schedule, ScheduledMessage

    got: list[float] = []
    decoy = Node("recorder", namespace="/other", context=ros_context)
    for t in ("/arm/activation", "/arm/length_cmd"):
        decoy.create_subscription(Float64, t, lambda m: None, 10)
    sched = Schedule((ScheduledMessage(0.0, "activation", 0.5),
                      ScheduledMessage(0.0, "length_cmd", 1150.0)), 0.01, "test")
    player = ProtocolPlayer(sched, context=ros_context, namespace="/arm", parameter_overrides=[
        Parameter("wait_for_nodes", value=["/arm/muscle"]),
        Parameter("start_delay_s", value=0.0), Parameter("subscriber_timeout_s", value=20.0)])
    spinner.add(decoy, player.node)
    try:
        time.sleep(1.0)  # the decoy is matched, the named node is not there
        assert player.state == "waiting" and sum(player.sent.values()) == 0
        assert player.missing_nodes() == ["/arm/muscle"]
        target = Node("muscle", namespace="/arm", context=ros_context)
        for t in ("/arm/activation", "/arm/length_cmd"):
            target.create_subscription(Float64, t, lambda m: got.append(m.data), 10)
        spinner.add(target)
        end = time.monotonic() + 10
        while not player.done and time.monotonic() < end:
            time.sleep(0.02)
        assert player.done and player.sent == {"activation": 1, "length_cmd": 1}
    finally:
        player.destroy()
    with pytest.raises(PlayerError, match="not a fully qualified node name"):
        ProtocolPlayer(sched, context=ros_context, parameter_overrides=[
            Parameter("wait_for_nodes", value=["muscle"])])
