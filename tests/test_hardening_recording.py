"""Hardening of the recording code (issue 17): a full disk while writing, damaged footers.

The full-disk tests mount a small tmpfs (root only; skipped otherwise).
"""

from __future__ import annotations

import contextlib
import os
import subprocess
from pathlib import Path

import pytest

from xbridge_ros.recording import RecordingError, RecordingWriter, read_recording

TOPICS = {"/a": "std_msgs/msg/Float64", "/b": "std_msgs/msg/Float64MultiArray"}


@contextlib.contextmanager
def small_disk(tmp_path: Path, size: str = "300k"):
    """A tmpfs of ``size`` mounted at tmp_path/disk (unmounted afterwards)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    mnt = tmp_path / "disk"
    mnt.mkdir(parents=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


@pytest.mark.parametrize("layout", ["file", "bag"])
def test_a_full_disk_stops_the_writer_with_one_line_and_leaves_a_readable_file(
        tmp_path, layout) -> None:
    import numpy as np

    with small_disk(tmp_path) as disk:
        path = disk / ("run.mcap" if layout == "file" else "run")
        rng = np.random.default_rng(1)
        w = RecordingWriter(path, TOPICS, compression="none", chunk_size=16 * 1024,
                            flush_interval_s=1e9)
        written = 0
        with pytest.raises(RecordingError) as err:
            for k in range(1_000_000):
                w.write_many(k * 1000, {"/a": float(k), "/b": rng.random(8)})
                written = k + 1
        msg = str(err.value)
        assert "\n" not in msg and "[Errno 28]" in msg and "last complete chunk" in msg
        assert w.closed and w.failed == msg
        w.write("/a", 10**12, 1.0)  # dropped, counted, no raise
        w.close()  # idempotent, no raise
        assert w.messages_dropped == 1
        rec = read_recording(path)
        assert rec.truncated
        got = rec.values("/a")
        assert 100 < len(got) <= written
        assert got.tolist() == [float(k) for k in range(len(got))]  # a clean prefix


def test_a_full_disk_at_close_is_one_recording_error(tmp_path) -> None:
    with small_disk(tmp_path, "64k") as disk:
        w = RecordingWriter(disk / "run.mcap", {"/a": "std_msgs/msg/Float64"},
                            compression="none", chunk_size=10**9, flush_interval_s=1e9)
        for k in range(10_000):  # ~400 kB buffered in the open chunk
            w.write("/a", k, float(k))
        with pytest.raises(RecordingError) as err:
            w.close()
        assert "\n" not in str(err.value) and "[Errno 28]" in str(err.value)
        w.close()
        rec = read_recording(disk / "run.mcap")  # the header, no complete chunk
        assert rec.truncated and rec.message_count == 0


def test_damage_in_a_footer_or_summary_is_not_reported_as_a_killed_writer(tmp_path) -> None:
    """A finished file (it ends in the MCAP magic) whose summary or footer is damaged is a
    one-line RecordingError naming the damage; a file cut short is still truncated=True."""
    src = tmp_path / "ok.mcap"
    with RecordingWriter(src, {"/a": "std_msgs/msg/Float64"}, chunk_size=512) as w:
        for k in range(500):
            w.write("/a", k, float(k))
    data = src.read_bytes()
    footer = len(data) - 8 - 29  # footer record: opcode, length (8), 20-byte body; magic
    cases = {
        "footer opcode": data[:footer] + b"\x7f" + data[footer + 1:],
        "footer length": data[:footer + 1] + b"\xff" * 8 + data[footer + 9:],
        "summary record": data[:footer - 30] + b"\xee" * 20 + data[footer - 10:],
    }
    for what, damaged in cases.items():
        f = tmp_path / "damaged.mcap"
        f.write_bytes(damaged)
        with pytest.raises(RecordingError) as err:
            read_recording(f)
        msg = str(err.value)
        assert "corrupt MCAP file" in msg and "\n" not in msg, (what, msg)
        assert "truncated" not in msg and "killed" not in msg, (what, msg)
    f.write_bytes(data[:footer + 5])  # cut inside the footer: a writer killed at close
    assert read_recording(f).truncated


def test_per_topic_offered_qos_as_rosbag2_records_it(tmp_path) -> None:
    """Command topics get the publishers' offered QoS (as the graph reports them), the
    others the writer's default; recorded in the channel metadata and metadata.yaml."""
    from types import SimpleNamespace

    import yaml

    from xbridge_ros.recording.qos import qos_from_endpoints, qos_profile
    from xbridge_ros.recording.recorder import McapRecorder

    best = SimpleNamespace(history="keep_last", depth=5, reliability="best_effort",
                           durability="volatile", deadline=0, lifespan=0,
                           liveliness="automatic", liveliness_lease_duration=0,
                           avoid_ros_namespace_conventions=False)
    pubs = [SimpleNamespace(qos_profile=best), SimpleNamespace(qos_profile=best)]
    assert [p["reliability"] for p in qos_from_endpoints(pubs)] == ["best_effort"] * 2
    assert qos_from_endpoints([])[0]["reliability"] == "reliable"
    rec = McapRecorder(tmp_path / "run", {"k": "v"},
                       command_topics={"activation": "/m/activation"},
                       output_topics={"force": "/m/force"}, applied_topic="/m/applied",
                       area_m2=lambda: 0.0, qos=qos_profile(depth=7),
                       command_qos={"/m/activation": qos_from_endpoints(pubs)})
    rec.close()
    got = read_recording(tmp_path / "run").channel_metadata
    act = yaml.safe_load(got["/m/activation"]["offered_qos_profiles"])
    force = yaml.safe_load(got["/m/force"]["offered_qos_profiles"])
    assert [p["reliability"] for p in act] == ["best_effort", "best_effort"]
    assert [(p["reliability"], p["depth"]) for p in force] == [("reliable", 7)]
    info = yaml.safe_load((tmp_path / "run" / "metadata.yaml").read_text())
    topics = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
              for t in info["rosbag2_bagfile_information"]["topics_with_message_count"]}
    assert len(topics["/m/activation"]) == 2 and topics["/m/force"][0]["depth"] == 7
    with pytest.raises(ValueError, match="not in topics"):
        RecordingWriter(tmp_path / "x.mcap", {"/a": "std_msgs/msg/Float64"},
                        topic_qos={"/b": None})


def _recorder(path, background, on_error=None):
    from xbridge_ros.recording.recorder import McapRecorder
    return McapRecorder(path, {"k": "v"}, command_topics={"activation": "/m/activation"},
                        output_topics={"force": "/m/force", "slack": "/m/slack"},
                        applied_topic="/m/applied", area_m2=lambda: 0.0,
                        background=background, on_error=on_error)


def test_background_recorder_writes_what_the_synchronous_one_does(tmp_path):
    """muscle_node's recorder writes in its own thread: the calls only queue rows, the
    file gets the same messages in the same order, and close writes what is queued."""
    import time

    import numpy as np

    from xbridge_ros.runtime.scheduler import TickRecord
    files = {}
    for background in (False, True):
        rec = _recorder(tmp_path / f"run_{background}.mcap", background)
        assert (rec._thread is not None) == background
        t = 10**9
        for k in range(3000):
            t += 10**6
            rec.on_commands([(t - 500 + j, "activation", (k + j) % 7 / 7, True, "")
                             for j in range(3)])
            rec.on_tick_applied(TickRecord(k, 1, 0.5, 1160.0, 0, t, {}))
            rec.on_outputs(t, {"force": k * 0.5, "slack": k % 2 == 0})
            if k == 1500:
                time.sleep(0.02)  # the thread writes meanwhile
        rec.close()
        files[background] = read_recording(rec.path)
    a, b = files[False], files[True]
    assert a.message_count == b.message_count == 3000 * 6
    for topic in ("/m/activation", "/m/force", "/m/slack", "/m/applied"):
        assert (a.times_ns(topic) == b.times_ns(topic)).all()
        assert np.array_equal(a.values(topic), b.values(topic), equal_nan=True)


def test_background_recorder_stops_on_a_write_error_and_reports_it_once(tmp_path):
    """A write that fails in the thread (here: a log time going backwards) stops the
    recording with one error; later calls are ignored, close still finishes."""
    import time

    errors = []
    rec = _recorder(tmp_path / "run.mcap", True, errors.append)
    rec.on_outputs(2 * 10**9, {"force": 1.0, "slack": False})
    rec.on_outputs(10**9, {"force": 2.0, "slack": False})  # backwards: RecordingError
    end = time.monotonic() + 5
    while not errors and time.monotonic() < end:
        time.sleep(0.01)
    rec.on_outputs(3 * 10**9, {"force": 3.0, "slack": False})
    rec.close()
    assert len(errors) == 1 and "log time goes backwards" in errors[0]
    assert rec.failed == errors[0] and rec.closed
