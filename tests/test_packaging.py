"""The package as users install it: ament_python metadata, colcon build, `ros2 run` lookup."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from configparser import ConfigParser
from pathlib import Path

import pytest
import yaml
from conftest import import_ros

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = ("muscle_node", "protocol_player", "xbridge")
#: rosdep keys known to rosdistro; every other key must be defined in rosdep/xbridge_ros.yaml
ROSDISTRO_KEYS = {
    "rclpy", "std_msgs", "std_srvs", "rosgraph_msgs", "ament_index_python",
    "rcl_interfaces", "builtin_interfaces", "sensor_msgs", "diagnostic_msgs",
    "geometry_msgs",
    "python3-numpy", "python3-scipy", "python3-yaml", "python3-matplotlib", "python3-numba",
    "python3-pytest", "python3-hypothesis",
}


def test_package_xml_is_format_3_ament_python_with_resolvable_keys():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "xbridge_ros"
    assert root.find("export/build_type").text == "ament_python"
    keys = {e.text for tag in ("depend", "exec_depend", "test_depend", "build_depend")
            for e in root.findall(tag)}
    assert {"rclpy", "std_msgs", "std_srvs", "rosgraph_msgs"} <= keys
    custom = yaml.safe_load((ROOT / "rosdep" / "xbridge_ros.yaml").read_text())
    unresolved = keys - ROSDISTRO_KEYS - set(custom)
    assert not unresolved, f"rosdep keys without a rule: {unresolved}"
    for key, rule in custom.items():
        assert rule["ubuntu"]["pip"]["packages"], key
    assert (ROOT / "resource" / "xbridge_ros").is_file()


def test_setup_cfg_installs_executables_where_ros2_run_looks():
    cfg = ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    assert cfg["install"]["install_scripts"] == "$base/lib/xbridge_ros"
    assert cfg["develop"]["script_dir"] == "$base/lib/xbridge_ros"


def test_plain_install_does_not_require_ros_wheels(tmp_path):
    subprocess.run([sys.executable, "setup.py", "-q", "egg_info", "--egg-base", str(tmp_path)],
                   cwd=ROOT, check=True, capture_output=True)
    requires = (next(tmp_path.glob("*.egg-info")) / "requires.txt").read_text()
    base, _, extras = requires.partition("\n[")
    assert "numpy" in base and "mcap" in base
    assert "ros-" not in base, "a plain `pip install .` would pull ROS wheels"
    assert "[ros]" in "[" + extras and "ros-rclpy" in extras


def source_files() -> list[str]:
    """The files a clone holds (tracked plus untracked-but-not-ignored)."""
    if shutil.which("git") and (ROOT / ".git").exists():
        out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                             cwd=ROOT, capture_output=True, text=True, check=True).stdout
        return [f for f in out.splitlines() if (ROOT / f).is_file()]
    skip = {".venv", "build", "install", "log", ".git", "__pycache__", "out"}
    return [str(p.relative_to(ROOT)) for p in ROOT.rglob("*")
            if p.is_file() and not skip & set(p.relative_to(ROOT).parts)]


@pytest.fixture(scope="module")
def colcon_ws(tmp_path_factory):
    if shutil.which("colcon", path=str(Path(sys.executable).parent)) is None:
        pytest.skip("colcon is not installed in this environment")
    ws = tmp_path_factory.mktemp("ws")
    src = ws / "src" / "xbridge_ros"
    for rel in source_files():
        dest = src / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, dest)
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    proc = subprocess.run(
        [str(Path(sys.executable).parent / "colcon"), "build", "--base-paths", "src"],
        cwd=ws, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return ws


def sourced_env(ws: Path) -> dict[str, str]:
    """The environment after `. install/setup.sh` (what users get from sourcing)."""
    script = f". '{ws}/install/setup.sh' && env -0"
    out = subprocess.run(["sh", "-c", script], capture_output=True, check=True,
                         env={**os.environ, "AMENT_PREFIX_PATH": sys.prefix}).stdout
    env = dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


def ros2_run_path(ws: Path, executable: str) -> Path:
    """Resolve an executable as `ros2 run xbridge_ros <executable>` does."""
    code = ("from ament_index_python.packages import get_package_prefix;"
            "print(get_package_prefix('xbridge_ros'))")
    prefix = subprocess.run([sys.executable, "-c", code], env=sourced_env(ws), cwd=ws,
                            capture_output=True, text=True, check=True).stdout.strip()
    return Path(prefix) / "lib" / "xbridge_ros" / executable


def test_colcon_install_layout_and_ament_index(colcon_ws):
    for exe in EXECUTABLES:
        path = ros2_run_path(colcon_ws, exe)
        assert path.is_file() and os.access(path, os.X_OK), path
        assert path.is_relative_to(colcon_ws / "install")
    code = ("import xbridge_ros, xbridge_ros.resources as r;"
            "from ament_index_python.packages import get_package_share_directory as s;"
            "print(xbridge_ros.__file__); print(r.config_dir()); print(s('xbridge_ros'))")
    out = subprocess.run([sys.executable, "-c", code], env=sourced_env(colcon_ws),
                         cwd=colcon_ws, capture_output=True, text=True, check=True)
    module, config, share = out.stdout.split()
    install = str(colcon_ws / "install")
    assert module.startswith(install), "the installed copy, not the checkout, is imported"
    assert config.startswith(share) and config.startswith(install)
    installed = {p.name for p in Path(config).glob("*.yaml")}
    assert "muscle.yaml" in installed
    assert {p.name for p in (Path(config) / "protocols").glob("*.yaml")} >= {"demo.yaml"}
    assert (Path(share) / "package.xml").is_file()


def test_installed_xbridge_runs(colcon_ws, tmp_path):
    exe = ros2_run_path(colcon_ws, "xbridge")
    proc = subprocess.run([str(exe), "--version"], env=sourced_env(colcon_ws),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.startswith("xbridge ")


@pytest.mark.ros
def test_installed_muscle_node_runs_and_publishes(colcon_ws, ros_domain):
    rclpy = import_ros("rclpy")
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    domain = ros_domain  # reserved by conftest, exported to os.environ
    env = sourced_env(colcon_ws)
    # sourcing install/setup.sh keeps the test's private domain and localhost discovery
    assert env.get("ROS_DOMAIN_ID") == str(domain), env.get("ROS_DOMAIN_ID")
    assert env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
    config = subprocess.run(
        [sys.executable, "-c", "import xbridge_ros.resources as r; print(r.config_dir())"],
        env=env, capture_output=True, text=True, check=True).stdout.strip()
    exe = ros2_run_path(colcon_ws, "muscle_node")
    node = subprocess.Popen(
        [str(exe), "--ros-args", "--params-file", f"{config}/muscle.yaml",
         "-p", "publish_rate_hz:=200.0", "-p", "initial_activation:=1.0"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        sub_node = rclpy.create_node("packaging_probe", context=ctx)
        got: list[float] = []
        sub_node.create_subscription(Float64, "force", lambda m: got.append(m.data), 10)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(sub_node)
        deadline = time.monotonic() + 30
        while len(got) < 50 and time.monotonic() < deadline and node.poll() is None:
            ex.spin_once(timeout_sec=0.1)
        assert node.poll() is None, node.stdout.read()
        assert len(got) >= 50, "no force published by the installed muscle_node"
        assert got[-1] > got[0] > 0  # activation 1: force rises from rest
    finally:
        node.terminate()
        try:
            node.wait(timeout=15)
        finally:
            if node.poll() is None:
                node.kill()
        rclpy.shutdown(context=ctx)
    assert node.returncode == 0
