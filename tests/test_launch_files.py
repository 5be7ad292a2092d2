"""The shipped launch files (launch/*.launch.py), loaded against a stand-in of the launch
API (tests/launch_standin.py): every executable they start is one of setup.py's console
scripts and every parameter they give is one the node declares, with its type."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from launch_standin import (
    DeclareLaunchArgument,
    LaunchConfiguration,
    Node,
    RegisterEventHandler,
    arguments,
    load_launch_file,
    node_parameters,
)

from xbridge_ros.ros.body_node import PARAMS as BODY_PARAMETERS
from xbridge_ros.ros.muscle_parameters import MUSCLE_PARAMETERS, PER_MUSCLE

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch"
FILES = ("muscle.launch.py", "limb.launch.py", "hopper.launch.py")
#: parameters rclpy declares on every node
RCLPY_PARAMETERS = {"use_sim_time": False}


def console_scripts() -> set[str]:
    text = (ROOT / "setup.py").read_text()
    block = text[text.index("entry_points={"):]
    block = block[:block.index("]")]
    return set(re.findall(r'"(\w+) = [\w.]+:\w+"', block))


def nodes(desc) -> list[Node]:
    return [e for e in desc.entities if isinstance(e, Node)]


def _same_type(value, default) -> bool:
    if isinstance(default, bool) or isinstance(value, bool):
        return type(value) is type(default)
    if isinstance(default, list):
        return isinstance(value, list) and all(isinstance(v, str) for v in value)
    return type(value) is type(default)


def check_parameters(node: Node, params: dict) -> None:
    """Every parameter is declared by the node, with the declared type."""
    if node.executable == "muscle_node":
        table = {k: s.default for k, s in MUSCLE_PARAMETERS.items()}
        muscles = params.get("muscles", [])
        for m in muscles:
            table.update({f"{m}.{p}": MUSCLE_PARAMETERS[p].default for p in PER_MUSCLE})
    else:
        table = {k: default for k, (default, _) in BODY_PARAMETERS.items()}
    table.update(RCLPY_PARAMETERS)
    for name, value in params.items():
        assert name in table, f"{node.executable} has no parameter {name!r}"
        assert _same_type(value, table[name]), (
            f"{node.executable} parameter {name}: {value!r} is not a "
            f"{type(table[name]).__name__}")


@pytest.mark.parametrize("name", FILES)
def test_launch_file_uses_real_executables_and_parameters(name) -> None:
    desc = load_launch_file(LAUNCH / name)
    declared = {a.name for a in desc.entities if isinstance(a, DeclareLaunchArgument)}
    args = arguments(desc)
    assert nodes(desc)
    for node in nodes(desc):
        assert node.package == "xbridge_ros"
        assert node.executable in console_scripts(), node.executable
        for value in (node.name, node.namespace):  # every argument used is declared
            if isinstance(value, LaunchConfiguration):
                assert value.variable_name in declared
        check_parameters(node, node_parameters(node, args, ROOT))


def test_muscle_launch_takes_namespace_params_file_and_recording(tmp_path) -> None:
    desc = load_launch_file(LAUNCH / "muscle.launch.py")
    (node,) = nodes(desc)
    params = node_parameters(node, arguments(desc), ROOT)
    assert params["record_path"] == "" and params["muscles"] == []  # config/muscle.yaml
    own = tmp_path / "arm.yaml"
    own.write_text("/**:\n  ros__parameters:\n    cross_section_area_m2: 2.0e-4\n"
                   "    record_path: from_file.mcap\n")
    args = arguments(desc, {"namespace": "/arm", "params_file": str(own),
                            "record_path": "run.mcap"})
    params = node_parameters(node, args, ROOT)
    assert params == {"cross_section_area_m2": 2.0e-4, "record_path": "run.mcap"}
    check_parameters(node, params)
    assert args["namespace"] == "/arm"


def test_limb_launch_runs_a_set_of_muscles(tmp_path) -> None:
    from xbridge_ros.runtime.muscle_config import build_loop

    desc = load_launch_file(LAUNCH / "limb.launch.py")
    (node,) = nodes(desc)
    params = node_parameters(node, arguments(desc), ROOT)
    assert params["muscles"] == ["soleus", "gastrocnemius", "tibialis_anterior"]
    assert params["per_muscle_topics"] is True
    own = tmp_path / "limb.yaml"
    own.write_text("/**:\n  ros__parameters:\n    a.cross_section_area_m2: 2.0e-4\n")
    args = arguments(desc, {"muscles": "[a, b]", "params_file": str(own),
                            "per_muscle_topics": "false"})
    params = node_parameters(node, args, ROOT)
    assert params["muscles"] == ["a", "b"] and params["per_muscle_topics"] is False
    check_parameters(node, params)
    # the parameters build the muscle loop the node would run
    v = {k: s.default for k, s in MUSCLE_PARAMETERS.items()} | {
        k: val for k, val in params.items() if k in MUSCLE_PARAMETERS}
    per = {m: v | {k.split(".", 1)[1]: val for k, val in params.items()
                   if k.startswith(m + ".")} for m in params["muscles"]}
    loop = build_loop(v, sim_time=False, muscles=per)
    assert [m.area_m2 for m in loop.muscles] == [2.0e-4, 0.0]


def test_hopper_launch_pairs_body_and_muscle_and_ends_with_the_body() -> None:
    desc = load_launch_file(LAUNCH / "hopper.launch.py")
    muscle, body = nodes(desc)
    assert (muscle.executable, body.executable) == ("muscle_node", "body_node")
    args = arguments(desc, {"duration_s": "0.5", "record_path": "hop.mcap"})
    mp, bp = node_parameters(muscle, args, ROOT), node_parameters(body, args, ROOT)
    assert bp["duration_s"] == 0.5 and bp["record_path"] == "hop.mcap"
    assert mp["use_sim_time"] is True and mp["mode"] == "mtu"
    assert mp["publish_rate_hz"] == 1.0 / bp["loop_dt_s"]
    # the muscle's schedule is anchored where body_node anchors the lockstep
    assert mp["sim_time_anchor_s"] == bp.get("anchor_time_s",
                                             BODY_PARAMETERS["anchor_time_s"][0])
    assert Path(mp["params_file"]).is_file()
    assert muscle.namespace is body.namespace or (
        muscle.namespace.variable_name == body.namespace.variable_name)
    (handler,) = [e for e in desc.entities if isinstance(e, RegisterEventHandler)]
    assert handler.event_handler.target_action is body


def test_a_wrong_parameter_or_executable_is_caught(tmp_path) -> None:
    bad = tmp_path / "bad.launch.py"
    bad.write_text(
        "from launch import LaunchDescription\nfrom launch_ros.actions import Node\n"
        "def generate_launch_description():\n"
        "    return LaunchDescription([Node(package='xbridge_ros', executable='muscle_node',"
        " name='m', parameters=[{'dt': 0.001, 'qos_depth': 10.0}])])\n")
    (node,) = nodes(load_launch_file(bad))
    with pytest.raises(AssertionError, match="no parameter 'dt'"):
        check_parameters(node, node_parameters(node, {}, ROOT))
    with pytest.raises(AssertionError, match="qos_depth: 10.0 is not a int"):
        check_parameters(node, {"qos_depth": 10.0})
    assert "muscle_nod" not in console_scripts()
