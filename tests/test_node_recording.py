"""Recording by muscle_node: in-process under sim time (read back by rosbags, replayed bit for
bit), the ``~/record`` service, and the installed executable stopped by SIGINT, SIGTERM and
SIGKILL while recording.

Real rclpy on a private Context and DDS domain (conftest.py); under ``use_sim_time`` the test
publishes ``/clock`` itself, so every tick and its log time are known.
"""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import SimTimeProbe, installed_executable

from xbridge_ros.cli.main import main as xbridge
from xbridge_ros.core.model import HalfSarcomere
from xbridge_ros.recording import read_recording
from xbridge_ros.replay import replay_file, verify

MS = 1_000_000  # ns
OUTS = ("tension", "bound_fraction", "slack", "hs_length")


def rosbags_messages(path: Path) -> tuple[dict[str, str], list[tuple[str, int, object]]]:
    """Topic types and every (topic, log time ns, value) as rosbags' AnyReader decodes them."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = []
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if not hasattr(msg, "data"):  # JointState, DiagnosticArray: the message
                out.append((conn.topic, t, msg))
                continue
            data = msg.data
            out.append((conn.topic, t, tuple(float(v) for v in data)
                        if conn.msgtype.endswith("MultiArray") else data))
    return types, out


@pytest.mark.ros
def test_in_process_recording_rosbags_and_bit_identical_replay(ros_context, spinner,
                                                               tmp_path, monkeypatch,
                                                               capsys) -> None:
    """Namespace + remap, commands (one rejected), a runtime area change, a reset, the
    ~/record service stopping and restarting mid-run; both files read back by rosbags with
    every message and type, and replayed bit-identically."""
    from rclpy.parameter import Parameter

    from xbridge_ros.ros.muscle_node import MuscleNode

    monkeypatch.chdir(tmp_path)
    run = tmp_path / "run.mcap"
    node = MuscleNode(context=ros_context, namespace="/arm",
                      cli_args=["--ros-args", "-r", "force:=tension"],
                      parameter_overrides=[
                          Parameter("use_sim_time", value=True), Parameter("dt_s", value=0.001),
                          Parameter("publish_rate_hz", value=100.0),
                          Parameter("initial_activation", value=0.5),
                          Parameter("record_path", value=str(run))])
    probe = SimTimeProbe(ros_context, "/arm", ("activation", "length_cmd"), OUTS,
                         name="rec_probe")
    t = probe.start(spinner, node, 500 * 10**9 + 7, pause_s=0.05)  # anchor (no steps)
    sent = []  # (topic, value) of every command, in order
    ticks = []  # clock times that produced outputs

    def cmd(topic: str, value: float) -> None:
        probe.command(**{topic: value})
        sent.append((f"/arm/{topic}", value))
        time.sleep(0.05)

    def tick(n: int = 1) -> None:
        nonlocal t
        for _ in range(n):
            t += 10 * MS
            probe.tick(t)
            ticks.append(t)

    tick(5)
    cmd("activation", 1.0)
    cmd("length_cmd", 1170.0)
    tick(5)
    cmd("activation", 1.5)  # rejected, but recorded as received
    cmd("length_cmd", 1100.0)  # release: slack
    tick(5)
    assert node.set_parameters([Parameter("cross_section_area_m2", value=1e-4)])[0].successful
    tick(3)
    node.reset_muscle()
    tick(4)
    n_first = len(ticks)
    msg = probe.call_record(False)
    assert msg.startswith("stopped; wrote") and str(run) in msg
    tick(3)  # not recorded
    cmd("length_cmd", 1150.0)  # not recorded
    msg = probe.call_record(True)
    second = tmp_path / "run_1.mcap"  # record_path exists: numbered variant
    assert msg == f"recording to {second}"
    assert probe.call_record(True).startswith("already recording")
    tick(4)
    cmd("activation", 0.2)
    tick(4)
    node.close()
    received = {k: list(v) for k, v in probe.data.items()}
    sub_names = {s.topic_name for s in (*node.subscriptions, *node.polled_subscriptions)}
    pub_names = {p.topic_name for p in node.publishers}
    spinner.executor.remove_node(node)
    node.destroy_node()

    topics = {"/arm/activation": "std_msgs/msg/Float64",
              "/arm/length_cmd": "std_msgs/msg/Float64",
              "/arm/tension": "std_msgs/msg/Float64",
              "/arm/bound_fraction": "std_msgs/msg/Float64",
              "/arm/slack": "std_msgs/msg/Bool", "/arm/hs_length": "std_msgs/msg/Float64",
              "/arm/muscle/applied": "std_msgs/msg/Float64MultiArray",
              # the primary outputs and the diagnostics, as published
              "/arm/muscle_states": "sensor_msgs/msg/JointState",
              "/arm/muscle_activity": "sensor_msgs/msg/JointState",
              "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
    assert {"/arm/activation", "/arm/length_cmd"} <= sub_names  # the real subscriptions
    assert set(topics) - {"/arm/activation", "/arm/length_cmd",
                          "/arm/muscle/applied"} <= pub_names
    for path, tick_slice, cmd_slice in ((run, slice(0, n_first), slice(0, 4)),
                                        (second, slice(n_first + 3, None), slice(5, None))):
        types, msgs = rosbags_messages(path)
        assert types == topics
        want_ticks = ticks[tick_slice]
        got_cmds = [(tp, v) for tp, _, v in msgs if tp.endswith(("activation", "length_cmd"))]
        assert got_cmds == sent[cmd_slice]
        for key in OUTS:
            rows = [(tt, v) for tp, tt, v in msgs if tp == f"/arm/{key}"]
            assert [tt for tt, _ in rows] == want_ticks  # log time = node (sim) clock
            offset = 0 if path == run else n_first + 3
            assert [v for _, v in rows] == received[key][offset:offset + len(want_ticks)]
        for key in ("muscle_states", "muscle_activity"):  # one per published tick
            rows = [(tt, v) for tp, tt, v in msgs if tp == f"/arm/{key}"]
            assert [tt for tt, _ in rows] == want_ticks
        states = [v for tp, _, v in msgs if tp == "/arm/muscle_states"]
        tension = [v for tp, _, v in msgs if tp == "/arm/tension"]
        assert [list(m.name) for m in states[:1]] == [["muscle"]]
        assert [float(m.effort[0]) for m in states] == tension
        applied = [v for tp, _, v in msgs if tp == "/arm/muscle/applied"]
        assert all(row[1] == 10.0 for row in applied)  # 10 ms ticks of 1 ms steps
        rec = read_recording(path)
        assert not rec.truncated
        meta = rec.metadata["xbridge"]
        assert meta["backend"] == HalfSarcomere().backend and meta["dt_s"] == "0.001"
        assert json.loads(meta["applied_fields"])[:5] == [
            "first_step", "n_steps", "f_act", "cmd_length_nm", "reset_flag"]
        assert "offered_qos_profiles" in rec.channel_metadata["/arm/tension"]
        assert "rosbag2" in rec.metadata
        # replay: bit-identical, through the CLI and the library
        capsys.readouterr()
        assert xbridge(["replay", str(path), "--verify"]) == 0
        assert "verify: OK, bit-identical" in capsys.readouterr().out
        rec, info, result = replay_file(path, verify_outputs=True)
        devs, _ = verify(rec, info, result)
        assert [d.mismatches for d in devs] == [0, 0, 0, 0]
    # the first file: commands held per tick, rejected ones ignored, area, reset
    rec = read_recording(run)
    a = rec.values("/arm/muscle/applied")
    assert list(a[:, 4]) == [1] + [0] * 17 + [1, 0, 0, 0]
    assert list(a[:, 2]) == [0.5] * 5 + [1.0] * 13 + [0.5] * 4
    assert list(a[:, 3]) == [1160.0] * 5 + [1170.0] * 5 + [1100.0] * 8 + [1160.0] * 4
    assert list(a[:, 5]) == [0.0] * 15 + [1e-4] * 7
    assert any(rec.values("/arm/slack"))
    # the second file started mid-run (not at a reset): the start state makes it exact
    meta = read_recording(second).metadata["xbridge"]
    assert int(meta["start_steps_since_reset"]) == 4 * 10 + 3 * 10


def _wait_for(pattern: str, proc: subprocess.Popen, lines: list[str], timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        if re.search(pattern, line):
            return
    raise AssertionError(f"no {pattern!r} in:\n{''.join(lines)}")


@pytest.mark.ros
@pytest.mark.slow
def test_executable_records_through_sigint_sigterm_and_sigkill(ros_domain, tmp_path) -> None:
    """Three muscle_node processes record at 1 kHz (wall clock); SIGINT and SIGTERM lose
    nothing (ticks and steps of the shutdown summary all in a complete file that replays
    bit-identically); after SIGKILL the file is read to its last chunk, losing < 1 s."""
    exe = installed_executable("muscle_node")
    procs = {}
    for name in ("sigint", "sigterm", "sigkill"):
        procs[name] = subprocess.Popen(
            [exe, "--ros-args", "-r", f"__ns:=/{name}", "-p", "initial_activation:=1.0",
             "-p", f"record_path:={tmp_path / name}.mcap", "-p",
             "cross_section_area_m2:=1e-4"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    logs = {name: [] for name in procs}
    try:
        for name, p in procs.items():
            _wait_for(r"recording to", p, logs[name], 30)
        time.sleep(1.5)  # record ~1.5 s at 1 kHz (ticks while the others start)
        procs["sigkill"].send_signal(signal.SIGKILL)
        killed_ns = time.time_ns()
        for sig, name in ((signal.SIGINT, "sigint"), (signal.SIGTERM, "sigterm")):
            procs[name].send_signal(sig)
        for name, p in procs.items():
            _out, err = p.communicate(timeout=20)
            logs[name].append(err)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.communicate()
    for name in ("sigint", "sigterm"):
        log = "".join(logs[name])
        assert procs[name].returncode == 0, log
        summary = re.search(r"summary: ticks=(\d+) steps=(\d+) skipped_steps=(\d+)", log)
        n_ticks, n_steps, skipped = map(int, summary.groups())
        rec = read_recording(tmp_path / f"{name}.mcap")
        assert not rec.truncated, f"{name}: no footer"
        applied = rec.values(f"/{name}/muscle/applied")
        # (3 nodes on a small box tick slower than 1 kHz, and a busy one starts ticking
        # late; each tick catches up the steps due)
        assert len(applied) == n_ticks > 20 and applied[:, 1].sum() == n_steps > 100
        assert all(len(rec.messages[f"/{name}/{k}"]) == n_ticks
                   for k in ("force", "bound_fraction", "slack", "hs_length"))
        assert applied[0, 4] == 1 and skipped == 0
        rec, info, result = replay_file(tmp_path / f"{name}.mcap", verify_outputs=True)
        assert [d.mismatches for d in verify(rec, info, result)[0]] == [0, 0, 0, 0]
        assert result.force[-1] == pytest.approx(1e-4 * 1.62e5, rel=0.05)  # N, activated
    assert procs["sigkill"].returncode == -signal.SIGKILL
    path = tmp_path / "sigkill.mcap"
    with pytest.raises(Exception, match="truncated"):
        replay_file(path)
    rec, info, result = replay_file(path, verify_outputs=True, allow_truncated=True)
    assert rec.truncated and result.steps > 100
    assert [d.mismatches for d in verify(rec, info, result)[0]] == [0, 0, 0, 0]
    lost_s = (killed_ns - int(result.t_ns[-1])) / 1e9
    print(f"SIGKILL while recording at 1 kHz: last recorded tick {lost_s:.3f} s before the kill")
    assert 0 <= lost_s < 1.0, f"lost {lost_s:.3f} s of data"
    assert not math.isnan(lost_s)
