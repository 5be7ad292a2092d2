"""Recordings made by an earlier version replay with today's code.

The recordings in tests/data/recordings_v0.1 were made by real muscle_node runs of commit
d38c89b (see the README there): one in the plain length mode (the replay's block path) and
one in mtu mode with calcium activation and the spindle (the driver path). The one in
tests/data/recordings_v0.2 was made by commit 366627a, before the slack onset rule, and
falls slack at rest (see the README there).

They carry no platform fingerprint (the field came later), so on every machine they are
"platform unknown": the last bits are the processor's (numba's code for its CPU, numpy's
SIMD), not the code's, and the guarantee is the cross-platform one of
:mod:`xbridge_ros.replay.verdict` -- every continuous output within 1e-9 of its range,
slack flags equal but where the force is of rounding size. Bit-identity on
the recording's own platform is tested by recording and replaying on the running machine
(tests/test_replay.py, tests/test_node_recording.py). Replayed with a rule the recording
did not have (the slack onset rule on demo_rest), the outputs move far beyond the
tolerance: the check has teeth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from xbridge_ros.cli.main import main as xbridge
from xbridge_ros.core.model import numba_available
from xbridge_ros.replay import load as replay_load
from xbridge_ros.replay import replay_file, verify
from xbridge_ros.replay.verdict import judge, platform_match

DATA = Path(__file__).resolve().parent / "data"
#: run -> (ticks, ticks with published outputs)
RUNS = {"recordings_v0.1/demo_length": (6218, 6218),
        "recordings_v0.1/mtu_calcium_spindle": (6218, 6218),
        "recordings_v0.2/demo_rest": (7831, 7789)}


def _judged(name: str):
    rec, info, result = replay_file(DATA / name, verify_outputs=True)
    devs, note = verify(rec, info, result)
    match = platform_match(info.metadata, info.backend, result.backend)
    return rec, info, result, devs, note, match


@pytest.mark.parametrize("name", sorted(RUNS))
def test_old_recording_replays_within_the_cross_platform_tolerance(name) -> None:
    if not numba_available():
        pytest.skip("recorded with the numba backend")
    rec, info, result, devs, note, match = _judged(name)
    assert info.package_version == "0.1.0" and result.n_ticks == RUNS[name][0]
    if name.endswith("demo_rest"):  # the case of the old rule: slack at rest
        assert result.outputs["slack"][-1000:].all()
    assert note == "" and match.status == "unknown"
    assert {d.output for d in devs} == set(info.output_topics)
    assert all(d.compared == RUNS[name][1] for d in devs)
    verdict = judge(devs, match)
    assert verdict.ok and not verdict.exact, verdict.line
    assert verdict.worst_relative <= 1e-9
    # slack flags differ only where the total force is of rounding size: below the
    # default force tolerance (1e-6 N m^-2, ~6e-12 of isometric; these recordings predate
    # it and decide slack on the sign of such a force, MODEL_SPEC "Slack")
    got = np.array([bool(m[1]) for m in rec.messages[info.output_topics["slack"]]])
    flips = np.nonzero(got != result.outputs["slack"][result.published])[0]
    assert verdict.slack_flips == len(flips)
    assert np.all(np.abs(result.force_stress[result.published][flips]) <= 1e-6)


def test_the_tolerance_has_teeth_on_an_old_recording(monkeypatch) -> None:
    if not numba_available():
        pytest.skip("recorded with the numba backend")
    # demo_rest replayed with the slack onset rule it was not recorded with
    legacy = {k: v for k, v in replay_load._LEGACY_SLACK.items()
              if k != "slack_only_when_shortened"}
    monkeypatch.setattr(replay_load, "_LEGACY_SLACK", legacy)
    *_, devs, _, match = _judged("recordings_v0.2/demo_rest")
    verdict = judge(devs, match)
    assert not verdict.ok and verdict.worst_relative > 1e-3, verdict.line


def test_cli_verifies_an_old_recording_with_its_platform_line(capsys) -> None:
    rc = xbridge(["replay", str(DATA / "recordings_v0.1/demo_length"), "--verify"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert ("verify: OK, platform unknown, recorded without a fingerprint: within 1e-09 of "
            "each output's range") in out or "verify: OK, bit-identical (platform unknown" in out
