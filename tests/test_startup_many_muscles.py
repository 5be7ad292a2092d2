"""muscle_node start-up with many or oddly named muscles: one-line errors that name the
muscle, and a SIGINT during a long start-up that ends the process at once."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest
from conftest import import_ros, installed_executable

pytestmark = pytest.mark.ros


def _startup_error(context, **params) -> str:
    import_ros()
    from rclpy.parameter import Parameter

    from xbridge_ros.ros.muscle_node import MuscleNode, NodeStartupError
    with pytest.raises(NodeStartupError) as err:
        MuscleNode(context=context,
                   parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    assert "\n" not in str(err.value)
    return str(err.value)


def test_a_bad_per_muscle_preset_names_its_muscle(ros_context) -> None:
    why = _startup_error(ros_context, muscles=["a", "b"], **{"b.preset": "nope"})
    assert why.startswith("muscle b: unknown preset 'nope'") and "b.preset" in why


def test_a_bad_node_level_preset_blames_no_muscle(ros_context) -> None:
    why = _startup_error(ros_context, muscles=["a", "b"], preset="nope")
    assert why.startswith("unknown preset 'nope'")


@pytest.mark.parametrize("per_muscle_topics", [True, False])
def test_a_too_long_muscle_name_is_one_line(ros_context, per_muscle_topics) -> None:
    name = "x" * 250
    why = _startup_error(ros_context, muscles=["a", name],
                         per_muscle_topics=per_muscle_topics)
    assert why.startswith(f"muscle name '{'x' * 24}...xxxxxxxx' (250 characters) gives the ")
    assert "refuses" in why and "use a shorter name" in why and len(why) < 400


def test_the_executable_says_it_in_one_line(ros_domain) -> None:
    exe = installed_executable("muscle_node")
    out = subprocess.run([exe, "--ros-args", "-p", f"muscles:=[{'y' * 250}]"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines()[-1].startswith(
        "[muscle_node] error: muscle name 'yyyy")


def test_sigint_during_a_long_start_up_stops_at_once(ros_context) -> None:
    from rclpy.node import Node

    exe = installed_executable("muscle_node")
    muscles = ",".join(f"m{i}" for i in range(400))  # tens of seconds of entities
    probe = Node("startup_probe", context=ros_context)
    proc = subprocess.Popen([exe, "--ros-args", "-p", f"muscles:=[{muscles}]"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 60  # until the node is in the graph: it is being built
        while "muscle" not in probe.get_node_names() and time.monotonic() < end:
            time.sleep(0.05)
        assert "muscle" in probe.get_node_names()
        time.sleep(0.5)  # well into making its entities
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        probe.destroy_node()
    assert proc.returncode == 0, err
    assert "stopped during start-up" in err and "muscle ready" not in err
    assert "Traceback" not in err
    # 1 s is the target (a few ms: the signal is handled between two entities); the bound
    # leaves room for a busy machine; before, the build and the teardown ran to the end
    assert took < 3.0, took
