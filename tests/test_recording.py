"""Tests of the MCAP recording library (xbridge_ros.recording). All times are integer ns."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import import_ros, ros_missing
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from xbridge_ros import recording
from xbridge_ros.recording import (
    BOOL,
    FLOAT64,
    FLOAT64_MULTI_ARRAY,
    RecordingError,
    RecordingWriter,
    read_recording,
    require_channels,
)

T0 = 1_700_000_000_000_000_000  # an epoch-like start time, ns
DT = 1_000_000  # 1 kHz tick, ns
TOPICS = {
    "/muscle/force": FLOAT64,
    "/muscle/length": FLOAT64,
    "/muscle/bound_fraction": FLOAT64,
    "/muscle/slack": BOOL,
    "/muscle/state": FLOAT64_MULTI_ARRAY,
}
XBRIDGE_META = {
    "params": json.dumps({"k_on": 20.0, "k_off": 5.0, "n_bins": 64}),
    "package_version": "0.1.0",
    "dt": "0.001",
}


def tick_values(i: int) -> dict[str, object]:
    """Deterministic message values of tick ``i``."""
    return {
        "/muscle/force": 0.25 * i - 3.0,
        "/muscle/length": 1.0 + 1e-3 * i,
        "/muscle/bound_fraction": (i % 97) / 97.0,
        "/muscle/slack": i % 3 == 0,
        "/muscle/state": tuple(float(i + k) / 7.0 for k in range(i % 4)),
    }


def write_ticks(writer: RecordingWriter, start: int, stop: int) -> None:
    for i in range(start, stop):
        writer.write_many(T0 + i * DT, tick_values(i))


def expected_messages(ticks: range) -> list[tuple[str, int, object]]:
    """``(topic, log_time_ns, value)`` in write order for the given ticks."""
    return [(topic, T0 + i * DT, v) for i in ticks for topic, v in tick_values(i).items()]


def flatten(rec: recording.Recording) -> list[tuple[str, int, object]]:
    """Messages of ``rec`` in the tick/topic order used by ``expected_messages``."""
    items = [(t, topic, v) for topic, msgs in rec.messages.items() for t, v in msgs]
    order = {topic: k for k, topic in enumerate(TOPICS)}
    items.sort(key=lambda x: (x[0], order[x[1]]))
    return [(topic, t, v) for t, topic, v in items]


def make_recording(path: Path, n_ticks: int = 200, **kwargs) -> RecordingWriter:
    writer = RecordingWriter(path, TOPICS, metadata={"xbridge": XBRIDGE_META}, **kwargs)
    write_ticks(writer, 0, n_ticks)
    writer.close()
    return writer


# ---------------------------------------------------------------------------------------
# message definitions
# ---------------------------------------------------------------------------------------


def std_msgs_share() -> Path | None:
    """The installed std_msgs ``msg`` directory (AMENT_PREFIX_PATH, then sys.prefix/share)."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    for prefix in prefixes:
        candidate = Path(prefix) / "share" / "std_msgs" / "msg"
        if (candidate / "Float64.msg").is_file():
            return candidate
    return None


def normalize_msg(text: str) -> list[str]:
    """A .msg text without comments, blank lines and whitespace differences."""
    lines = (" ".join(line.split("#", 1)[0].split()) for line in text.splitlines())
    return [line for line in lines if line]


MSG_FILES = ["Float64", "Bool", "Float64MultiArray", "MultiArrayLayout", "MultiArrayDimension",
             "Header", "sensor_msgs/JointState", "builtin_interfaces/Time",
             "diagnostic_msgs/DiagnosticArray", "diagnostic_msgs/DiagnosticStatus",
             "diagnostic_msgs/KeyValue"]


@pytest.mark.parametrize("name", MSG_FILES)
def test_msg_defs_match_installed_std_msgs(name):
    """msg_defs equal the installed definitions (std_msgs unless named), ignoring comments
    and whitespace."""
    share = std_msgs_share()
    if share is None:
        ros_missing("installed std_msgs share directory not found")
    pkg, _, name = name.rpartition("/")
    pkg = pkg or "std_msgs"
    ours = (recording.msg_defs_dir() / pkg / "msg" / f"{name}.msg").read_text()
    theirs = (share.parent.parent / pkg / "msg" / f"{name}.msg").read_text()
    assert normalize_msg(ours) == normalize_msg(theirs)
    assert normalize_msg(ours), "empty definition"


@pytest.mark.parametrize("msg_type", recording.SUPPORTED_TYPES)
def test_type_hashes_match_installed_std_msgs(msg_type):
    share = std_msgs_share()
    if share is None:
        ros_missing("installed std_msgs share directory not found")
    pkg, _, name = msg_type.split("/")
    info = json.loads((share.parent.parent / pkg / "msg" / f"{name}.json").read_text())
    hashes = {h["type_name"]: h["hash_string"] for h in info["type_hashes"]}
    assert recording.TYPE_HASHES[msg_type] == hashes[msg_type]


def test_schema_text_uses_rosbag2_dependency_convention():
    sep = "=" * 80
    text = recording.schema_text(FLOAT64_MULTI_ARRAY)
    assert text == (
        "MultiArrayLayout layout\nfloat64[] data\n"
        f"{sep}\nMSG: std_msgs/MultiArrayLayout\n"
        "MultiArrayDimension[] dim\nuint32 data_offset\n"
        f"{sep}\nMSG: std_msgs/MultiArrayDimension\n"
        "string label\nuint32 size\nuint32 stride\n"
    )
    assert recording.schema_text(FLOAT64) == "float64 data\n"
    assert recording.schema_text("std_msgs/Bool") == "bool data\n"


def test_msg_defs_dir_lookup_order(tmp_path, monkeypatch):
    source = Path(recording.__file__).resolve().parents[2] / "msg_defs"
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "nowhere"))
    assert recording.msg_defs_dir() == source  # source tree fallback

    pip_prefix = tmp_path / "pip"
    (pip_prefix / "share" / "xbridge_ros" / "msg_defs").mkdir(parents=True)
    monkeypatch.setattr(sys, "prefix", str(pip_prefix))
    assert recording.msg_defs_dir() == pip_prefix / "share" / "xbridge_ros" / "msg_defs"

    import_ros("ament_index_python")
    ament_prefix = tmp_path / "install"
    index = ament_prefix / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / "xbridge_ros").write_text("")
    (ament_prefix / "share" / "xbridge_ros" / "msg_defs").mkdir(parents=True)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(ament_prefix))
    assert recording.msg_defs_dir() == ament_prefix / "share" / "xbridge_ros" / "msg_defs"


# ---------------------------------------------------------------------------------------
# CDR encoding
# ---------------------------------------------------------------------------------------

# Fast-CDR leaves alignment padding uninitialized, so rclpy's padding bytes are arbitrary;
# ours are zero. The comparison is byte-for-byte everywhere except at these offsets.
PADDING = {FLOAT64: (), BOOL: (5, 6, 7), FLOAT64_MULTI_ARRAY: (16, 17, 18, 19)}


def assert_same_cdr(ours: bytes, theirs: bytes, msg_type: str) -> None:
    if msg_type == FLOAT64_MULTI_ARRAY and len(theirs) == 20:
        # empty data: Fast-CDR appends 4 alignment bytes that rosbags rejects; we omit them
        assert len(ours) == 16
        theirs = theirs[:16]
    assert len(ours) == len(theirs)
    pad = PADDING[msg_type]
    for k, (a, b) in enumerate(zip(ours, theirs)):
        if k in pad:
            assert a == 0
        else:
            assert a == b, f"byte {k} differs: {ours.hex()} vs {theirs.hex()}"


finite_or_special = st.floats(allow_nan=True, allow_infinity=True, width=64)


@pytest.fixture(scope="module")
def rclpy_serialize():
    import_ros("rclpy")
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Bool, Float64, Float64MultiArray

    def serialize(msg_type, value):
        if msg_type == FLOAT64:
            return serialize_message(Float64(data=value))
        if msg_type == BOOL:
            return serialize_message(Bool(data=value))
        return serialize_message(Float64MultiArray(data=list(value)))

    return serialize


@pytest.mark.parametrize(
    ("msg_type", "value"),
    [
        (FLOAT64, 0.0),
        (FLOAT64, -0.0),
        (FLOAT64, 1.5),
        (FLOAT64, -1e300),
        (FLOAT64, math.inf),
        (FLOAT64, 5e-324),
        (BOOL, True),
        (BOOL, False),
        (FLOAT64_MULTI_ARRAY, ()),
        (FLOAT64_MULTI_ARRAY, (3.0,)),
        (FLOAT64_MULTI_ARRAY, (1.0, -2.5, 1e-9, 4.0, 5.0)),
    ],
)
def test_cdr_matches_rclpy(rclpy_serialize, msg_type, value):
    ours = recording.cdr.ENCODERS[msg_type](value)
    assert_same_cdr(ours, rclpy_serialize(msg_type, value), msg_type)


@settings(max_examples=60, deadline=None)
@given(x=finite_or_special, flag=st.booleans(), arr=st.lists(finite_or_special, max_size=12))
def test_cdr_matches_rclpy_property(rclpy_serialize, x, flag, arr):
    assert_same_cdr(recording.encode_float64(x), rclpy_serialize(FLOAT64, x), FLOAT64)
    assert_same_cdr(recording.encode_bool(flag), rclpy_serialize(BOOL, flag), BOOL)
    assert_same_cdr(
        recording.encode_float64_multi_array(arr),
        rclpy_serialize(FLOAT64_MULTI_ARRAY, arr),
        FLOAT64_MULTI_ARRAY,
    )


def same_float(a: float, b: float) -> bool:
    return struct.pack("<d", a) == struct.pack("<d", b)


@settings(max_examples=100, deadline=None)
@given(x=finite_or_special, flag=st.booleans(), arr=st.lists(finite_or_special, max_size=20))
def test_cdr_roundtrip_own_and_mcap_ros2_decoders(x, flag, arr):
    from mcap_ros2._dynamic import generate_dynamic

    dec = {t: generate_dynamic(t, recording.schema_text(t))[t] for t in recording.SUPPORTED_TYPES}
    data = recording.encode_float64(x)
    assert same_float(recording.decode_float64(data), x)
    assert same_float(dec[FLOAT64](data).data, x)
    data = recording.encode_bool(flag)
    assert recording.decode_bool(data) is flag
    assert dec[BOOL](data).data is flag
    data = recording.encode_float64_multi_array(arr)
    ours = recording.decode_float64_multi_array(data)
    theirs = dec[FLOAT64_MULTI_ARRAY](data)
    assert len(ours) == len(arr) == len(theirs.data)
    assert all(same_float(a, b) for a, b in zip(ours, arr))
    assert all(same_float(a, b) for a, b in zip(theirs.data, arr))
    assert theirs.layout.dim == [] and theirs.layout.data_offset == 0
    # a numpy array encodes to the same bytes as the equivalent list
    assert recording.encode_float64_multi_array(np.array(arr, dtype=float)) == data


def test_decoders_accept_big_endian_and_layouts():
    assert recording.decode_float64(b"\x00\x00\x00\x00" + struct.pack(">d", 1.5)) == 1.5
    # a layout with one dimension (label "x"), as another publisher might send
    payload = struct.pack("<I", 1) + struct.pack("<I", 2) + b"x\x00\x00\x00"  # dim, label
    payload += struct.pack("<IIII", 2, 1, 0, 2) + bytes(4)  # size, stride, offset, n, pad
    assert len(payload) == 32  # the doubles start 8-aligned in the payload
    payload += struct.pack("<2d", 7.0, 8.0)
    assert recording.decode_float64_multi_array(b"\x00\x01\x00\x00" + payload) == (7.0, 8.0)
    try:
        from rclpy.serialization import serialize_message
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout
    except ImportError:
        pass
    else:
        dim = MultiArrayDimension(label="x", size=2, stride=1)
        msg = Float64MultiArray(layout=MultiArrayLayout(dim=[dim]), data=[7.0, 8.0])
        assert recording.decode_float64_multi_array(serialize_message(msg)) == (7.0, 8.0)
    with pytest.raises(RecordingError):
        recording.decode_float64(b"\x00\x01\x00\x00\x01")
    with pytest.raises(RecordingError):
        recording.decode_float64_multi_array(b"\x00\x01\x00\x00" + struct.pack("<III", 0, 0, 9))


# ---------------------------------------------------------------------------------------
# written files, read by independent readers
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("layout", ["bag", "file"])
def test_rosbags_reads_every_message(tmp_path, layout):
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    path = tmp_path / ("RUN" if layout == "bag" else "run.mcap")
    writer = make_recording(path, n_ticks=300)
    if layout == "bag":
        assert writer.mcap_path == path / "RUN_0.mcap"
        assert (path / "metadata.yaml").is_file()
    else:
        assert writer.mcap_path == path and not (tmp_path / "metadata.yaml").exists()

    typestore = get_typestore(Stores.ROS2_KILTED)
    got = []
    with Reader(path) as reader:
        assert reader.message_count == 5 * 300
        assert reader.start_time == T0
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS
        assert {c.topic: c.msgcount for c in reader.connections} == dict.fromkeys(TOPICS, 300)
        for conn in reader.connections:
            (qos,) = conn.ext.offered_qos_profiles
            assert conn.ext.serialization_format == "cdr"
            assert qos.reliability == QosReliability.RELIABLE
            assert qos.durability == QosDurability.VOLATILE
            assert qos.history == QosHistory.KEEP_LAST and qos.depth == 10
        for conn, timestamp, raw in reader.messages():
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            value = msg.data
            if conn.msgtype == FLOAT64_MULTI_ARRAY:
                assert list(msg.layout.dim) == [] and msg.layout.data_offset == 0
                value = tuple(float(v) for v in value)
            got.append((conn.topic, timestamp, value))
    assert got == expected_messages(range(300))


def test_mcap_ros2_reads_every_message(tmp_path):
    from mcap_ros2.decoder import DecoderFactory

    writer = make_recording(tmp_path / "RUN", n_ticks=150, compression="lz4")
    got = []
    with open(writer.mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            t: "ros2msg" for t in set(TOPICS.values())
        }
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert channel.metadata["offered_qos_profiles"].startswith("- history: keep_last\n")
            assert channel.metadata["topic_type_hash"] == recording.TYPE_HASHES[
                TOPICS[channel.topic]
            ]
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert schema.name == TOPICS[channel.topic]
            assert message.publish_time == message.log_time
            value = decoded.data
            if schema.name == FLOAT64_MULTI_ARRAY:
                value = tuple(value)
            got.append((channel.topic, message.log_time, value))
        assert set(reader.iter_metadata().__next__().metadata) == set(XBRIDGE_META)
    assert got == expected_messages(range(150))


def test_rosbag2_metadata_record_and_metadata_yaml(tmp_path):
    yaml = pytest.importorskip("yaml")
    writer = make_recording(tmp_path / "RUN", n_ticks=100)
    rec = read_recording(tmp_path / "RUN")
    assert set(rec.metadata) == {"xbridge", "rosbag2"}
    assert rec.metadata["xbridge"] == XBRIDGE_META
    embedded = yaml.safe_load(rec.metadata["rosbag2"]["serialized_metadata"])
    on_disk = yaml.safe_load((tmp_path / "RUN" / "metadata.yaml").read_text())
    assert on_disk["rosbag2_bagfile_information"] == embedded
    # every key rosbag2's version-9 YAML decoder requires
    assert embedded["version"] == 9
    assert embedded["storage_identifier"] == "mcap"
    assert embedded["duration"] == {"nanoseconds": 99 * DT}
    assert embedded["starting_time"] == {"nanoseconds_since_epoch": T0}
    assert embedded["message_count"] == 500
    assert embedded["compression_format"] == "" and embedded["compression_mode"] == ""
    assert embedded["relative_file_paths"] == ["RUN_0.mcap"]
    assert embedded["files"] == [
        {
            "path": "RUN_0.mcap",
            "starting_time": {"nanoseconds_since_epoch": T0},
            "duration": {"nanoseconds": 99 * DT},
            "message_count": 500,
        }
    ]
    assert embedded["custom_data"] == {} and isinstance(embedded["ros_distro"], str)
    topics = {t["topic_metadata"]["name"]: t for t in embedded["topics_with_message_count"]}
    assert set(topics) == set(TOPICS)
    for name, info in topics.items():
        meta = info["topic_metadata"]
        assert info["message_count"] == 100
        assert meta["type"] == TOPICS[name] and meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"] == recording.TYPE_HASHES[TOPICS[name]]
        assert meta["offered_qos_profiles"] == [recording.DEFAULT_QOS_PROFILE]
        # the channel carries the same profiles as YAML text
        qos_text = rec.channel_metadata[name]["offered_qos_profiles"]
        assert yaml.safe_load(qos_text) == meta["offered_qos_profiles"]
    assert recording.DEFAULT_QOS_PROFILE["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert writer.closed


def test_custom_qos_profiles(tmp_path):
    from rosbags.interfaces import QosDurability, QosReliability
    from rosbags.rosbag2 import Reader

    best_effort = recording.qos_profile(reliability="best_effort", depth=1)
    writer = RecordingWriter(tmp_path / "RUN", {"/a": FLOAT64}, qos=best_effort)
    writer.add_topic("/b", BOOL, qos=recording.qos_profile(durability="transient_local"))
    rclpy_qos = None
    try:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        rclpy_qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
        writer.add_topic("/c", FLOAT64, qos=rclpy_qos)
    except ImportError:
        pass
    writer.write("/a", T0, 1.0)
    writer.write("/b", T0, True)
    writer.close()
    with Reader(tmp_path / "RUN") as reader:
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert qos["/a"].reliability == QosReliability.BEST_EFFORT and qos["/a"].depth == 1
    assert qos["/b"].durability == QosDurability.TRANSIENT_LOCAL
    assert qos["/b"].reliability == QosReliability.RELIABLE
    if rclpy_qos is not None:
        assert qos["/c"].reliability == QosReliability.BEST_EFFORT and qos["/c"].depth == 5
        assert qos["/c"].deadline.sec == 0 and qos["/c"].deadline.nsec == 0


def test_read_recording_values(tmp_path):
    make_recording(tmp_path / "run.mcap", n_ticks=50)
    rec = read_recording(tmp_path / "run.mcap", expected_types=TOPICS)
    require_channels(rec, TOPICS)
    assert rec.truncated is False and rec.profile == "ros2"
    assert rec.types == TOPICS and rec.message_count == 250
    assert flatten(rec) == expected_messages(range(50))
    times = rec.times_ns("/muscle/force")
    assert times.dtype == np.int64 and list(times) == [T0 + i * DT for i in range(50)]
    force = rec.values("/muscle/force")
    assert force.dtype == np.float64 and force[4] == tick_values(4)["/muscle/force"]
    slack = rec.values("/muscle/slack")
    assert slack.dtype == np.bool_ and slack[3] and not slack[4]
    assert all(isinstance(v, float) for _, v in rec.messages["/muscle/force"])
    assert all(type(v) is bool for _, v in rec.messages["/muscle/slack"])
    assert all(isinstance(v, tuple) for _, v in rec.messages["/muscle/state"])
    with pytest.raises(RecordingError, match="different lengths"):
        rec.values("/muscle/state")
    with pytest.raises(RecordingError, match="no channel '/nope'"):
        rec.times_ns("/nope")


def test_reader_decodes_foreign_types_with_mcap_ros2(tmp_path):
    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        w.start(profile="ros2")
        sid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        cid = w.register_channel("/chatter", "cdr", sid)
        w.add_message(cid, 5, b"\x00\x01\x00\x00" + struct.pack("<I", 3) + b"hi\x00", 5)
        w.finish()
    rec = read_recording(path)
    assert rec.types == {"/chatter": "std_msgs/msg/String"}
    ((t, msg),) = rec.messages["/chatter"]
    assert t == 5 and msg.data == "hi"


# ---------------------------------------------------------------------------------------
# crash safety
# ---------------------------------------------------------------------------------------


def chunk_ends(path: Path) -> list[int]:
    """Byte offsets where each chunk record of a complete file ends."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return sorted(c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes)


def test_read_file_cut_at_arbitrary_bytes(tmp_path):
    path = tmp_path / "run.mcap"
    groups = [range(0, 7), range(7, 20), range(20, 24)]
    writer = RecordingWriter(path, TOPICS, metadata={"xbridge": XBRIDGE_META})
    for group in groups:
        write_ticks(writer, group.start, group.stop)
        writer.flush()  # one chunk per group
    writer.close()
    data = path.read_bytes()
    ends = chunk_ends(path)
    assert len(ends) == len(groups)
    full = expected_messages(range(groups[-1].stop))
    cut_path = tmp_path / "cut.mcap"
    # every byte around the chunk boundaries and the file ends, a stride elsewhere
    cuts = set(range(1, 64)) | set(range(0, len(data), 23)) | set(range(len(data) - 80, len(data)))
    for end in ends:
        cuts |= set(range(end - 12, end + 12))
    for cut in sorted(c for c in cuts if 0 < c < len(data)):
        cut_path.write_bytes(data[:cut])
        rec = read_recording(cut_path)
        assert rec.truncated, cut
        n_chunks = sum(1 for end in ends if end <= cut)
        n_ticks = groups[n_chunks - 1].stop if n_chunks else 0
        assert flatten(rec) == full[: 5 * n_ticks], cut
        if n_chunks:
            assert rec.metadata["xbridge"] == XBRIDGE_META
            assert rec.types == TOPICS
    rec = read_recording(path)
    assert not rec.truncated and flatten(rec) == full
    cut_path.write_bytes(b"")
    with pytest.raises(RecordingError, match="empty"):
        read_recording(cut_path)


CHILD = textwrap.dedent(
    """
    import sys, time
    from xbridge_ros.recording import RecordingWriter, FLOAT64, BOOL, FLOAT64_MULTI_ARRAY
    topics = {"/f": FLOAT64, "/l": FLOAT64, "/b": FLOAT64, "/s": BOOL,
              "/x": FLOAT64_MULTI_ARRAY}
    w = RecordingWriter(sys.argv[1], topics, metadata={"xbridge": {"dt": "0.001"}})
    start = time.perf_counter()
    tick = 0
    while True:
        w.write_many(tick * 1_000_000, {"/f": float(tick), "/l": 1.0, "/b": 0.5,
                                        "/s": tick % 2 == 0, "/x": (1.0, 2.0)})
        tick += 1
        if tick % 50 == 0:
            print(tick, flush=True)
        while time.perf_counter() < start + tick * 1e-3:
            pass
    """
)


def test_sigkill_loses_at_most_about_one_second(tmp_path):
    run = tmp_path / "RUN"
    env = dict(os.environ)
    package_parent = str(Path(recording.__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([package_parent, env.get("PYTHONPATH", "")])
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(run)], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        written = 0
        deadline = time.monotonic() + 30
        while written < 1200 and time.monotonic() < deadline:  # ~1.2 s of 1 kHz ticks
            line = child.stdout.readline()
            if not line:
                break
            written = int(line)
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
        child.stdout.close()
    assert written >= 1200, "child did not run"
    assert not (run / "metadata.yaml").exists()
    rec = read_recording(run)  # the directory, without metadata.yaml
    assert rec.truncated
    assert rec.metadata["xbridge"] == {"dt": "0.001"}
    ticks = [t // 1_000_000 for t, _ in rec.messages["/f"]]
    assert ticks == list(range(len(ticks)))
    assert all(len(rec.messages[t]) == len(ticks) for t in ("/l", "/b", "/s", "/x"))
    assert [v for _, v in rec.messages["/f"]] == [float(t) for t in ticks]
    assert written - len(ticks) <= 1000, f"lost {written - len(ticks)} ticks of {written}"


def snapshot(writer: RecordingWriter, tmp_path: Path, name: str) -> recording.Recording:
    """Copy the bytes of a file that is still being written and read the copy."""
    copy = tmp_path / name
    shutil.copyfile(writer.mcap_path, copy)
    return read_recording(copy)


def test_flush_interval_is_honoured(tmp_path):
    """Nothing reaches the file before the interval; the first write or timer call after
    it flushes. An injected clock: no assumption on how fast the machine runs the test."""
    now = [50.0]
    writer = RecordingWriter(
        tmp_path / "RUN", TOPICS, metadata={"xbridge": XBRIDGE_META}, flush_interval_s=0.2,
        clock=lambda: now[0],
    )
    write_ticks(writer, 0, 10)
    now[0] = 50.19
    assert not writer.maybe_flush()
    early = snapshot(writer, tmp_path, "a.mcap")
    assert early.truncated and early.message_count == 0  # still in the open chunk
    assert early.metadata["xbridge"] == XBRIDGE_META  # written at open
    now[0] = 50.25
    write_ticks(writer, 10, 11)  # the first write after the interval flushes
    snap = snapshot(writer, tmp_path, "b.mcap")
    assert snap.truncated and flatten(snap) == expected_messages(range(11))
    write_ticks(writer, 11, 15)
    assert not writer.maybe_flush()  # the interval restarts at the flush
    now[0] = 50.50
    assert writer.maybe_flush()  # a timer can flush while no messages arrive
    assert not writer.maybe_flush()
    snap = snapshot(writer, tmp_path, "c.mcap")
    assert flatten(snap) == expected_messages(range(15))
    writer.close()
    assert flatten(read_recording(tmp_path / "RUN")) == expected_messages(range(15))


def test_default_flush_clock_is_wall_time(tmp_path):
    """Without an injected clock the interval runs on real (monotonic) time."""
    writer = RecordingWriter(tmp_path / "RUN", TOPICS, flush_interval_s=0.05)
    write_ticks(writer, 0, 10)
    time.sleep(0.1)  # however slow the machine, at least 0.1 s have passed now
    assert writer.maybe_flush()
    assert flatten(snapshot(writer, tmp_path, "a.mcap")) == expected_messages(range(10))
    writer.close()
    with RecordingWriter(tmp_path / "x.mcap", TOPICS, flush_interval_s=3600) as w:
        write_ticks(w, 0, 10)
        assert not w.maybe_flush()  # an hour has not passed
        assert snapshot(w, tmp_path, "b.mcap").message_count == 0


def test_flush_interval_with_injected_clock(tmp_path):
    now = [100.0]
    writer = RecordingWriter(
        tmp_path / "run.mcap", TOPICS, flush_interval_s=0.5, clock=lambda: now[0]
    )
    counts = []
    for i in range(12):
        now[0] = 100.0 + 0.1 * i
        write_ticks(writer, i, i + 1)
        counts.append(snapshot(writer, tmp_path, f"s{i}.mcap").message_count)
    # flushes at the first write at or after 100.5 s and 101.0 s (+ rounding of 0.1 * i)
    first = counts.index(next(c for c in counts if c))
    assert first in (5, 6) and counts[first] == 5 * (first + 1)
    assert counts[:first] == [0] * first
    assert counts[-1] == 5 * 11 or counts[-1] == 5 * 12
    writer.close()


def test_close_is_idempotent_and_safe_mid_write(tmp_path):
    writer = RecordingWriter(tmp_path / "RUN", TOPICS)
    write_ticks(writer, 0, 3)

    class CloseWhileEncoding:
        """Stands in for a signal handler that calls close() in the middle of a write."""

        def __float__(self):
            writer.close()
            assert not writer.closed  # deferred until the write finishes
            return 42.0

    writer.write("/muscle/force", T0 + 3 * DT, CloseWhileEncoding())
    assert writer.closed
    writer.close()
    writer.close()
    writer.write("/muscle/force", T0 + 4 * DT, 1.0)  # dropped, not raised
    writer.write_many(T0 + 4 * DT, tick_values(4))
    assert writer.messages_dropped == 6
    rec = read_recording(tmp_path / "RUN")
    assert not rec.truncated and rec.message_count == 16
    assert rec.messages["/muscle/force"][-1] == (T0 + 3 * DT, 42.0)
    with RecordingWriter(tmp_path / "ctx.mcap", {"/a": BOOL}) as w:
        w.write("/a", 1, True)
    assert w.closed and read_recording(tmp_path / "ctx.mcap").messages == {"/a": [(1, True)]}


# ---------------------------------------------------------------------------------------
# errors
# ---------------------------------------------------------------------------------------


def test_garbage_and_corrupt_files(tmp_path):
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(RecordingError, match="not an MCAP file"):
        read_recording(garbage)
    with pytest.raises(RecordingError, match="no such recording"):
        read_recording(tmp_path / "missing.mcap")
    (tmp_path / "EMPTY_RUN").mkdir()
    with pytest.raises(RecordingError, match="no .mcap file"):
        read_recording(tmp_path / "EMPTY_RUN")

    path = tmp_path / "run.mcap"
    make_recording(path, n_ticks=40, compression="none")
    data = bytearray(path.read_bytes())
    data[chunk_ends(path)[0] - 5] ^= 0xFF  # inside the last message of the chunk
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="corrupt MCAP file") as err:
        read_recording(bad)
    assert "\n" not in str(err.value)

    data = bytearray(path.read_bytes())  # magic + garbage records
    garbage.write_bytes(bytes(data[:8]) + b"\x05" + struct.pack("<Q", 3) + b"abc" * 50)
    with pytest.raises(RecordingError, match="corrupt MCAP file"):
        read_recording(garbage)


def test_unexpected_type_and_missing_channel(tmp_path):
    path = tmp_path / "run.mcap"
    with RecordingWriter(path, {"/muscle/force": BOOL, "/a": FLOAT64}) as w:
        w.write("/muscle/force", 1, True)
    with pytest.raises(RecordingError, match="'/muscle/force'.*std_msgs/msg/Bool.*Float64"):
        read_recording(path, expected_types={"/muscle/force": "std_msgs/Float64"})
    rec = read_recording(path, expected_types={"/a": FLOAT64})
    require_channels(rec, {"/a": "std_msgs/msg/Float64"})
    with pytest.raises(RecordingError, match="no channel '/muscle/length'"):
        require_channels(rec, {"/a": FLOAT64, "/muscle/length": FLOAT64})
    with pytest.raises(RecordingError, match="'/muscle/force' .* has type std_msgs/msg/Bool"):
        require_channels(rec, {"/muscle/force": FLOAT64})


def test_time_going_backwards_is_an_error(tmp_path):
    path = tmp_path / "back.mcap"
    with open(path, "wb") as f:  # written with the raw writer, which does not check
        w = Writer(f)
        w.start(profile="ros2")
        sid = w.register_schema(FLOAT64, "ros2msg", b"float64 data\n")
        cid = w.register_channel("/muscle/force", "cdr", sid)
        other = w.register_channel("/other", "cdr", sid)
        for t in (10, 20, 20, 30):
            w.add_message(cid, t, recording.encode_float64(t), t)
        w.add_message(other, 5, recording.encode_float64(5), 5)  # fine: another channel
        w.add_message(cid, 25, recording.encode_float64(25), 25)
        w.finish()
    with pytest.raises(RecordingError, match="backwards on channel '/muscle/force'.*25 ns"):
        read_recording(path)

    with RecordingWriter(tmp_path / "w.mcap", {"/a": FLOAT64, "/b": FLOAT64}) as writer:
        writer.write("/a", 100, 1.0)
        writer.write("/a", 100, 1.0)
        writer.write("/b", 50, 1.0)
        with pytest.raises(RecordingError, match="backwards on '/a'"):
            writer.write("/a", 99, 1.0)
    assert read_recording(tmp_path / "w.mcap").message_count == 3


def test_writer_argument_errors(tmp_path):
    make_recording(tmp_path / "RUN", n_ticks=2)
    with pytest.raises(RecordingError, match="already exists"):
        RecordingWriter(tmp_path / "RUN", TOPICS)
    RecordingWriter(tmp_path / "RUN", {"/a": FLOAT64}, overwrite=True).close()
    assert read_recording(tmp_path / "RUN").types == {"/a": FLOAT64}
    with RecordingWriter(tmp_path / "x.mcap") as w:
        with pytest.raises(RecordingError, match="not registered"):
            w.write("/nope", 0, 1.0)
        with pytest.raises(RecordingError, match="unsupported message type"):
            w.add_topic("/s", "std_msgs/msg/String")
        w.add_topic("/a", FLOAT64)
        w.add_topic("/a", "std_msgs/Float64")  # same type again: fine
        with pytest.raises(RecordingError, match="already registered"):
            w.add_topic("/a", BOOL)
        with pytest.raises(TypeError):
            w.write("/a", 1.5, 1.0)  # log times are integer ns
        w.add_metadata("late", {"k": "v"})
    assert read_recording(tmp_path / "x.mcap").metadata["late"] == {"k": "v"}
    with pytest.raises(ValueError, match="reserved"):
        RecordingWriter(tmp_path / "y.mcap", metadata={"rosbag2": {}})
    with pytest.raises(TypeError, match="dict"):
        RecordingWriter(tmp_path / "z.mcap", metadata={"xbridge": {"dt": 0.001}})


# ---------------------------------------------------------------------------------------
# bulk writes (the timing lives in benchmarks/bench_recording.py)
# ---------------------------------------------------------------------------------------


def test_write_many_and_write_with_big_chunks_round_trip(tmp_path):
    """write_many and single writes interleaved with 8 s and 0.5 s chunks read back whole."""
    n_ticks = 4000
    writer = RecordingWriter(tmp_path / "RUN", TOPICS, flush_interval_s=3600)
    for i in range(n_ticks):
        writer.write_many(T0 + i * DT, tick_values(i))
    for i in range(n_ticks, 2 * n_ticks):
        for topic, value in tick_values(i).items():
            writer.write(topic, T0 + i * DT, value)
    writer.flush()  # 8 s of messages in one chunk
    write_ticks(writer, 2 * n_ticks, 2 * n_ticks + 500)
    writer.flush()  # 0.5 s of messages: the chunk a default interval flush writes
    writer.close()
    rec = read_recording(tmp_path / "RUN")
    assert not rec.truncated
    assert rec.message_count == 5 * (2 * n_ticks + 500)
    assert flatten(rec) == expected_messages(range(2 * n_ticks + 500))


def test_module_docstrings_name_units():
    for obj in (RecordingWriter, RecordingWriter.write, RecordingWriter.write_many,
                recording.Recording, read_recording, recording.qos_profile):
        assert obj.__doc__ and re.search(r"\bns\b", obj.__doc__), obj


def test_writer_is_thread_safe(tmp_path):
    import threading

    writer = RecordingWriter(tmp_path / "run.mcap", {"/a": FLOAT64, "/b": BOOL},
                             flush_interval_s=0.001)

    def produce(topic, value):
        for i in range(2000):
            writer.write(topic, i, value)

    threads = [threading.Thread(target=produce, args=a) for a in (("/a", 1.0), ("/b", True))]
    for t in threads:
        t.start()
    closer = threading.Thread(target=writer.close)
    for t in threads:
        t.join()
    closer.start()
    closer.join()
    rec = read_recording(tmp_path / "run.mcap")
    assert not rec.truncated
    assert rec.messages["/a"] == [(i, 1.0) for i in range(2000)]
    assert rec.messages["/b"] == [(i, True) for i in range(2000)]
    assert rec.values("/a").shape == (2000,)
