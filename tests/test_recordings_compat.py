"""Recordings made by an earlier version replay bit-identically with today's code.

The recordings in tests/data/recordings_v0.1 were made by real muscle_node runs of commit
d38c89b (see the README there): one in the plain length mode (the replay's block path) and
one in mtu mode with calcium activation and the spindle (the driver path). The one in
tests/data/recordings_v0.2 was made by commit 366627a, before the slack onset rule, and
falls slack at rest (see the README there).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from xbridge_ros.core.model import numba_available
from xbridge_ros.replay import replay_file, verify

DATA = Path(__file__).resolve().parent / "data"
#: run -> (ticks, ticks with published outputs)
RUNS = {"recordings_v0.1/demo_length": (6218, 6218),
        "recordings_v0.1/mtu_calcium_spindle": (6218, 6218),
        "recordings_v0.2/demo_rest": (7831, 7789)}


@pytest.mark.parametrize("name", sorted(RUNS))
def test_old_recording_replays_bit_identically(name) -> None:
    if not numba_available():
        pytest.skip("recorded with the numba backend; bit-identity holds on that backend")
    rec, info, result = replay_file(DATA / name, verify_outputs=True)
    assert info.package_version == "0.1.0" and result.n_ticks == RUNS[name][0]
    if name.endswith("demo_rest"):  # the case of the old rule: slack at rest
        assert result.outputs["slack"][-1000:].all()
    devs, note = verify(rec, info, result)
    assert note == ""
    assert {d.output for d in devs} == set(info.output_topics)
    for d in devs:
        assert d.compared == RUNS[name][1] and d.mismatches == 0, d
