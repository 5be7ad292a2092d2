"""Lint: ruff over the whole package, tests and benchmarks (config in ruff.toml), and the
layer contract of .importlinter (import-linter's ``lint-imports``: the layers' order,
rclpy only in ``ros``, no import circles; docs/architecture.md)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool(name: str) -> str:
    path = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    if path is None:
        pytest.skip(f"{name} is not installed (pip install -e '.[test]')")
    return path


def _lint_imports(package_parent: Path) -> subprocess.CompletedProcess:
    """``lint-imports`` with the project's .importlinter over the ``xbridge_ros`` found in
    ``package_parent`` (first on the path, so a copy shadows the installed package)."""
    path = [str(package_parent)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep)
                                    if p]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(path))
    return subprocess.run([_tool("lint-imports"), "--no-cache", "--no-logo",
                           str(ROOT / ".importlinter")],
                          cwd=package_parent, env=env, capture_output=True, text=True)


def test_ruff_is_clean():
    proc = subprocess.run([_tool("ruff"), "check", "--no-cache", "."], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_the_layer_contract_is_kept():
    proc = _lint_imports(ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "BROKEN" not in proc.stdout and "KEPT" in proc.stdout, proc.stdout


def test_the_layer_contract_catches_each_kind_of_break(tmp_path):
    """The contract is not vacuous: in a copy of the package, an upward import (core ->
    ros), rclpy in a ROS-free layer (recording) and a circle between two modules of one
    layer (runtime) each break their own contract."""
    _tool("lint-imports")
    copy = tmp_path / "xbridge_ros"
    shutil.copytree(ROOT / "xbridge_ros", copy,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc"))
    edits = {
        "core/numerics.py": "from ..ros import parameters as _upward  # noqa\n",
        "recording/qos.py": "import rclpy as _rclpy  # noqa\n",
        "runtime/modes.py": "from . import circle_b as _b  # noqa\n",
    }
    for rel, line in edits.items():
        path = copy / rel
        path.write_text(path.read_text() + "\n" + line)
    (copy / "runtime" / "circle_b.py").write_text("from . import modes as _a  # noqa\n")
    proc = _lint_imports(tmp_path)
    out = proc.stdout
    assert proc.returncode != 0, out
    assert "xbridge_ros.core is not allowed to import xbridge_ros.ros" in out, out
    assert "xbridge_ros.recording.qos -> rclpy" in out, out
    assert "No cycles are allowed in xbridge_ros.runtime" in out, out
    assert "KEPT" in out, out  # the contract the edits do not touch (cli and rclpy) still holds


def test_docs_architecture_names_every_layer_of_the_contract():
    """docs/architecture.md's table and .importlinter's layers are the same list, in the
    same order (the contract written down is the one checked)."""
    import configparser
    import re

    cfg = configparser.ConfigParser()
    cfg.read(ROOT / ".importlinter")
    layers = [name.strip().strip("()") for line in
              cfg["importlinter:contract:layers"]["layers"].split("\n") if line.strip()
              for name in re.split(r"[|:]", line)]
    doc = (ROOT / "docs" / "architecture.md").read_text()
    rows = re.findall(r"^\| `([a-z_]+)(?:/|\.py)`", doc, flags=re.M)
    rows += re.findall(r"^\| `[a-z_]+/` \\\| `([a-z_]+)/`", doc, flags=re.M)
    rows += re.findall(r"^\| `[a-z_]+\.py`, `([a-z_]+)\.py`", doc, flags=re.M)
    assert sorted(rows) == sorted(layers), (rows, layers)
    table = doc[doc.index("| layer (top to bottom)"):]
    first = [min(i for i in (table.find(f"`{name}/`"), table.find(f"`{name}.py`")) if i >= 0)
             for name in layers]
    assert first == sorted(first), "docs/architecture.md lists the layers in another order"
