"""The hopper on the co-simulation step: body_node (coupling:=cosim) + muscle_node
(step_mode:=cosim) as two processes on the test's private DDS domain.

The body's recording equals the offline loop bit for bit, whichever process starts first
and with the other seconds late, with a busy process beside them (no start-up race by
design: the start request is re-sent until answered, and every request is idempotent).
Bad input: body_node against a muscle that is not in cosim mode (a clear timeout naming
the graph, exit 1).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import installed_executable

pytest.importorskip("mujoco")

from xbridge_ros.body.muscles import load_hopper_muscle, muscle_file, ros_args  # noqa: E402
from xbridge_ros.body.replay import replay_hopping  # noqa: E402
from xbridge_ros.ros.body_node import muscle_node_parameters_for  # noqa: E402

MUSCLE = load_hopper_muscle()


def start_muscle(ns: str, coupling: str = "cosim") -> subprocess.Popen:
    args = ros_args(muscle_node_parameters_for(coupling, MUSCLE, 1e-3, muscle_file()))
    return subprocess.Popen([installed_executable("muscle_node"), "--ros-args",
                             "-r", f"__ns:={ns}", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def start_body(ns: str, *params: str) -> subprocess.Popen:
    cmd = [installed_executable("body_node"), "--ros-args", "-r", f"__ns:={ns}",
           "-p", "coupling:=cosim"]
    for p in params:
        cmd += ["-p", p]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stop(p: subprocess.Popen) -> str:
    if p.poll() is None:
        p.send_signal(2)
        try:
            return p.communicate(timeout=20)[1]
        except subprocess.TimeoutExpired:
            p.kill()
    return p.communicate()[1]


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("first, late_s", [("muscle", 3.0), ("body", 3.0)])
def test_cosim_closed_loop_equals_offline_in_either_start_order_under_load(
        ros_domain, tmp_path: Path, first: str, late_s: float) -> None:
    mcap = tmp_path / "hop.mcap"
    ns = f"/cosim_{first}"
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    muscle = body = None
    try:
        params = ("duration_s:=0.3", f"record_path:={mcap}", "perturbation_drop_m:=0.005",
                  "perturbation_after_s:=0.002")
        if first == "muscle":
            muscle = start_muscle(ns)
            time.sleep(late_s)
            body = start_body(ns, *params)
        else:
            body = start_body(ns, *params)
            time.sleep(late_s)
            muscle = start_muscle(ns)
        _, berr = body.communicate(timeout=240)
    finally:
        busy.kill()
        busy.wait()
        if body is not None and body.poll() is None:
            body.kill()
        merr = stop(muscle) if muscle is not None else ""
    assert body.returncode == 0, berr + merr
    assert "[body_node] done: steps=300" in berr and "coupling=cosim" in berr
    assert "cosim: starts=1 steps=300" in merr and "refused=0" in merr, merr
    r = replay_hopping(mcap)
    assert r["n_steps"] == 300
    assert r["identical"], r["max_abs_diff"]
    rec = r["recorded"]
    assert rec["contact"].max() == 1.0 and rec["ground_height_m"].min() == -0.005


@pytest.mark.ros
def test_body_against_a_muscle_not_in_cosim_mode_fails_with_one_line(ros_domain) -> None:
    muscle = start_muscle("/cosim_wrong", coupling="clock")  # /clock lockstep muscle
    try:
        body = start_body("/cosim_wrong", "startup_timeout_s:=3.0", "duration_s:=0.05")
        _, berr = body.communicate(timeout=120)
    finally:
        stop(muscle)
    assert body.returncode == 1, berr
    lines = [ln for ln in berr.splitlines() if ln.startswith("[body_node] error")]
    assert len(lines) == 1, berr
    assert "no muscle_node with step_mode:=cosim on the graph after startup_timeout_s=3 s" \
        in lines[0]


@pytest.mark.ros
def test_body_times_out_naming_a_muscle_node_that_does_not_answer(ros_context,
                                                                   spinner) -> None:
    """A node that takes the requests but never answers: body_node's one error line names
    it (and no deadlock)."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from xbridge_ros.ros.cosim import cosim_qos

    mute = Node("mute_muscle", namespace="/cosim_mute", context=ros_context)
    mute.create_subscription(JointState, "cosim/request", lambda m: None, cosim_qos())
    mute.create_publisher(JointState, "cosim/reply", cosim_qos())
    spinner.add(mute)
    t0 = time.monotonic()
    body = start_body("/cosim_mute", "first_step_timeout_s:=1.0", "duration_s:=0.05")
    _, berr = body.communicate(timeout=120)
    assert body.returncode == 1, berr
    lines = [ln for ln in berr.splitlines() if ln.startswith("[body_node] error")]
    assert len(lines) == 1, berr
    assert "no reply from the muscle node /cosim_mute/mute_muscle within 1 s" in lines[0]
    assert time.monotonic() - t0 < 60
