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
