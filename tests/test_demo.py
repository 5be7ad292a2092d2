"""The README's main job: ``xbridge demo`` runs muscle_node and protocol_player over ROS 2."""

from __future__ import annotations

import csv
import subprocess

import pytest
from conftest import installed_executable

pytestmark = pytest.mark.ros


def test_demo_drives_the_node_through_topics_records_and_verifies(ros_domain, tmp_path):
    installed_executable("muscle_node")
    installed_executable("protocol_player")
    xbridge = installed_executable("xbridge")
    out = tmp_path / "demo"
    # commands 0.5 s ahead of their stamps: a busy machine's stalls do not delay them past
    # their time (at the default 50 ms a late stretch command makes a length step)
    proc = subprocess.run([xbridge, "demo", "--out", str(out), "--rate-factor", "2.0",
                           "--stamped-lead-s", "0.5"],
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "bit-identical" in proc.stdout
    for name in ("demo.csv", "demo.png", "recording/metadata.yaml", "muscle_node.log"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert str(out / "demo.png") in proc.stdout
    with open(out / "demo.csv") as fp:
        rows = list(csv.DictReader(fp))
    force = [float(r["force_N_per_m2"]) for r in rows]
    slack = [float(r["slack"]) for r in rows]
    # the protocol activates to 1 at L0 (isometric 1.62e5 N m^-2), stretches, then a fast
    # release makes it slack; all of that must have reached the node through the topics
    assert 1.4e5 < max(force) < 5e5
    assert max(slack) == 1.0 and force[0] == 0.0
    # a second run into the same directory replaces the recording
    again = subprocess.run([xbridge, "demo", "--out", str(out), "--rate-factor", "4.0"],
                           capture_output=True, text=True, timeout=180)
    assert again.returncode == 0, again.stdout + again.stderr


def test_demo_refuses_an_unknown_protocol(tmp_path):
    xbridge = installed_executable("xbridge")
    proc = subprocess.run([xbridge, "demo", "--out", str(tmp_path), "--protocol", "nope"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "nope" in proc.stderr and "Traceback" not in proc.stderr
