"""Hardening of muscle_node (issue 17): a runtime rate change takes effect at once; a full
disk stops the recording, not the node.

Real rclpy nodes (in-process on a private Context and DDS domain, or the installed
executable), see conftest.py.
"""

from __future__ import annotations

import threading
import time

import pytest


class _TickTimes:
    """A node recorder hook that notes the monotonic time of every tick's outputs."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.times: list[float] = []
        self.steps = 0

    def on_command(self, *args) -> None:
        pass

    def on_tick_applied(self, record) -> None:
        self.steps += record.n_steps

    def on_outputs(self, t_ns, outputs) -> None:
        with self.cond:
            self.times.append(time.monotonic())
            self.cond.notify_all()

    def close(self) -> None:
        pass

    def count(self) -> int:
        with self.cond:
            return len(self.times)


@pytest.mark.ros
@pytest.mark.parametrize("tick_source", ["thread", "timer"])
def test_raising_publish_rate_takes_effect_at_once_without_skipping(ros_context, spinner,
                                                                    tick_source) -> None:
    """publish_rate_hz 0.1 -> 1000 at runtime: the next output comes within a few new
    periods (before the fix: after the rest of the old 10 s period), the node then ticks at
    1 kHz and no step is skipped, so model time keeps up with the clock."""
    from rclpy.parameter import Parameter

    from xbridge_ros.ros.muscle_node import MuscleNode

    node = MuscleNode(context=ros_context, parameter_overrides=[
        Parameter("dt_s", value=0.001), Parameter("publish_rate_hz", value=200.0),
        Parameter("tick_source", value=tick_source)])
    hook = _TickTimes()
    node.add_recorder(hook)
    spinner.add(node)
    try:
        end = time.monotonic() + 5
        while hook.count() < 20:
            assert time.monotonic() < end, "no ticks"
            time.sleep(0.01)
        assert node.set_parameters([Parameter("publish_rate_hz", value=0.1)])[0].successful
        time.sleep(0.4)
        n = hook.count()
        changed = time.monotonic()
        assert node.set_parameters([Parameter("publish_rate_hz", value=1000.0)])[0].successful
        with hook.cond:
            assert hook.cond.wait_for(lambda: len(hook.times) >= n + 300, timeout=5.0), \
                f"output stalled: {len(hook.times) - n} ticks in 5 s after the rate change"
            first = hook.times[n] - changed
        print(f"first output {first * 1e3:.1f} ms after publish_rate_hz 0.1 -> 1000")
        assert first < 0.25
        assert node.skipped_steps == 0
        # no lasting lag: every step due on the clock has run (the tick thread keeps up)
        sched = node.loop.scheduler
        with node.lock:
            due = sched.target_steps(node.get_clock().now().nanoseconds)
            assert due - sched.consumed <= 20
    finally:
        node.close()
        spinner.executor.remove_node(node)
        node.destroy_node()


def _read_until(proc, pattern: str, lines: list[str], timeout_s: float) -> str:
    import re
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        if re.search(pattern, line):
            return line
    raise AssertionError(f"no {pattern!r} in:\n{''.join(lines)}")


@pytest.mark.ros
def test_a_full_disk_stops_the_recording_not_the_node(ros_context, spinner, tmp_path) -> None:
    """Two muscle_node processes record onto 300 kB tmpfs disks, one by record_path, one by
    the ~/record service (into its working directory). When the disk is full each prints
    one error line and keeps running (before: OSError [Errno 28] reached the tick thread,
    exit 1 with a traceback); the files read back up to their last complete chunk; a
    second ~/record on the full disk is refused with one line; SIGINT exits 0."""
    import signal
    import subprocess

    from conftest import installed_executable
    from std_srvs.srv import SetBool
    from test_hardening_recording import small_disk

    from xbridge_ros.recording import read_recording

    exe = installed_executable("muscle_node")
    with small_disk(tmp_path / "a") as disk_a, small_disk(tmp_path / "b") as disk_b:
        procs = {
            "path": subprocess.Popen(
                [exe, "--ros-args", "-r", "__ns:=/full_a", "-p", "initial_activation:=1.0",
                 "-p", f"record_path:={disk_a / 'run.mcap'}"],
                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True),
            "service": subprocess.Popen(
                [exe, "--ros-args", "-r", "__ns:=/full_b", "-p", "initial_activation:=1.0"],
                cwd=disk_b, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True),
        }
        logs: dict[str, list[str]] = {k: [] for k in procs}
        from rclpy.node import Node
        client_node = Node("full_disk_client", context=ros_context)
        client = client_node.create_client(SetBool, "/full_b/muscle/record")
        spinner.add(client_node)
        try:
            _read_until(procs["path"], r"recording to", logs["path"], 30)
            _read_until(procs["service"], r"muscle ready", logs["service"], 30)

            def call(on: bool):
                assert client.wait_for_service(timeout_sec=10)
                fut = client.call_async(SetBool.Request(data=on))
                end = time.monotonic() + 10
                while not fut.done() and time.monotonic() < end:
                    time.sleep(0.01)
                assert fut.done()
                return fut.result()

            assert call(True).success
            for name in procs:
                line = _read_until(procs[name], r"stopped", logs[name], 60)
                assert "[Errno 28]" in line and "ERROR" in line, line
            time.sleep(1.0)
            assert all(p.poll() is None for p in procs.values()), logs  # still running
            res = call(True)  # the disk is still full
            assert not res.success and "[Errno 28]" in res.message and "\n" not in res.message
            for p in procs.values():
                p.send_signal(signal.SIGINT)
            for name, p in procs.items():
                _, err = p.communicate(timeout=30)
                logs[name].append(err)
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
                    p.communicate()
        for name, p in procs.items():
            log = "".join(logs[name])
            assert p.returncode == 0, log
            assert "Traceback" not in log and "summary: ticks=" in log
            errors = [ln for ln in log.splitlines() if "ERROR" in ln]
            assert len(errors) == (1 if name == "path" else 2), log
        rec = read_recording(disk_a / "run.mcap")
        assert rec.truncated and rec.message_count > 1000
        files = sorted(disk_b.glob("*.mcap")) + sorted(disk_b.glob("*/*.mcap"))
        assert files, list(disk_b.iterdir())
        rec = read_recording(files[0])
        assert rec.truncated and rec.message_count > 1000


@pytest.mark.ros
def test_a_non_utf8_params_file_is_one_line_and_exit_2(ros_domain, tmp_path) -> None:
    import subprocess

    from conftest import installed_executable

    bad = tmp_path / "latin1.yaml"
    bad.write_bytes(b"preset: th\xe9sis\n")
    r = subprocess.run([installed_executable("muscle_node"), "--ros-args", "-p",
                        f"params_file:={bad}"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    errors = [ln for ln in r.stderr.splitlines() if "error" in ln]
    assert len(errors) == 1 and "not UTF-8" in errors[0] and "Traceback" not in r.stderr
