"""``xbridge recover``: a recording cut short (SIGKILL) becomes readable by rosbags."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from xbridge_ros.cli.main import main as xbridge
from xbridge_ros.recording import RecordingError, RecordingWriter, read_recording
from xbridge_ros.recording.recover import recover_recording

TOPICS = {"/m/activation": "std_msgs/msg/Float64", "/m/slack": "std_msgs/msg/Bool",
          "/m/muscle/applied": "std_msgs/msg/Float64MultiArray"}


def rosbags_read(path: Path) -> dict[str, list[tuple[int, object]]]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        for conn, t, raw in reader.messages():
            data = reader.deserialize(raw, conn.msgtype).data
            out.setdefault(conn.topic, []).append(
                (t, tuple(float(v) for v in data) if conn.msgtype.endswith("MultiArray")
                 else data))
    return out


WRITER_SCRIPT = """
import sys, time
from xbridge_ros.recording import RecordingWriter
w = RecordingWriter(sys.argv[1], {topics!r}, flush_interval_s=0.05, chunk_size=4096)
k = 0
while True:
    w.write_many(10**9 + k * 10**6, {{"/m/activation": k / 1e4, "/m/slack": k % 3 == 0,
                                    "/m/muscle/applied": [float(k), 1.0, 2.5]}})
    k += 1
    if k == 3000:
        print("ready", flush=True)
    time.sleep(0.0001)
"""


def killed_recording(path: Path) -> Path:
    """A recording whose writer process was SIGKILLed while writing."""
    p = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT.format(topics=TOPICS),
                          str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        time.sleep(0.2)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    return path


@pytest.mark.parametrize("layout", ["file", "bag"])
def test_recover_makes_a_killed_recording_readable_by_rosbags(tmp_path, layout, capsys):
    path = killed_recording(tmp_path / ("run.mcap" if layout == "file" else "run"))
    before = read_recording(path)
    assert before.truncated and before.message_count > 3000
    if layout == "bag":
        assert not (path / "metadata.yaml").exists()
    with pytest.raises(Exception):  # noqa: B017 - rosbags refuses it (end magic / no metadata)
        rosbags_read(path)
    assert xbridge(["recover", str(path)]) == 0
    assert "1 of 1 file(s) rewritten" in capsys.readouterr().out
    after = read_recording(path)
    assert not after.truncated
    assert after.messages == before.messages and after.metadata.keys() >= {"rosbag2"}
    got = rosbags_read(path)
    assert got == {k: list(v) for k, v in before.messages.items()}
    if layout == "bag":
        import yaml
        info = yaml.safe_load((path / "metadata.yaml").read_text())
        info = info["rosbag2_bagfile_information"]
        assert info["message_count"] == before.message_count
        assert info["relative_file_paths"] == ["run_0.mcap"]
        qos = info["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"]
        assert qos[0]["reliability"] == "reliable"
    # recovering again changes nothing
    report = recover_recording(path)
    assert all(f.was_complete for f in report.files)
    assert read_recording(path).messages == before.messages


def test_recover_cuts_at_every_kind_of_byte_and_refuses_damage(tmp_path):
    src = tmp_path / "full.mcap"
    with RecordingWriter(src, TOPICS, chunk_size=2048, compression="lz4") as w:
        for k in range(2000):
            w.write_many(k * 1000, {"/m/activation": k / 2000, "/m/slack": bool(k % 2),
                                    "/m/muscle/applied": [k, 2.0]})
    data = src.read_bytes()
    for cut in (len(data) // 3, len(data) // 2 + 7, len(data) - 40):
        f = tmp_path / f"cut{cut}.mcap"
        f.write_bytes(data[:cut])
        before = read_recording(f)
        recover_recording(f)
        after = read_recording(f)
        assert not after.truncated and after.messages == before.messages
        assert rosbags_read(f) == {k: v for k, v in before.messages.items() if v}
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(data[:2000] + b"\xff" * 64 + data[2064:len(data) // 2])
    with pytest.raises(RecordingError, match="cannot recover"):
        recover_recording(bad)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello")
    assert xbridge(["recover", str(junk)]) == 2
    assert xbridge(["recover", str(tmp_path / "absent")]) == 2
    shutil.rmtree(tmp_path / "absent", ignore_errors=True)
