"""``xbridge replay``: exact re-simulation of recordings, verification, outputs, bad files.

ROS-free: the recordings are made by :func:`record_scripted_run`, which drives the node's
recorder, scheduler and model the way muscle_node does under sim time (the real node is
recorded and replayed in test_node_recording.py).
"""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import installed_executable

from xbridge_ros.cli.main import main as xbridge
from xbridge_ros.core.model import HalfSarcomere, numba_available
from xbridge_ros.core.platform_id import PLATFORM_KEY, platform_fingerprint
from xbridge_ros.recording import (
    BOOL,
    FLOAT64,
    encode_bool,
    encode_float64,
    encode_float64_multi_array,
    read_recording,
    schema_text,
)
from xbridge_ros.recording.scripted import record_scripted_run
from xbridge_ros.replay import replay_file, resimulate, verify

DT = 0.001
N_TICKS = 300
STEPS_PER_TICK = 5
RESET_AT = 200
AREA = 2e-4
ENC = {FLOAT64: encode_float64, BOOL: encode_bool,
       "std_msgs/msg/Float64MultiArray": encode_float64_multi_array}


def commands(n: int = N_TICKS) -> np.ndarray:
    """(f_act, length nm) per tick: activation steps, a stretch, a fast release (slack)."""
    k = np.arange(n)
    f_act = np.where(k < 20, 0.0, np.where(k < 150, 1.0, 0.3))
    length = np.where(k < 80, 1160.0, np.where(k < 120, 1175.0, 1100.0 + 0.1 * (k % 7)))
    return np.column_stack([f_act, length])


@pytest.fixture(scope="module")
def run_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("replay") / "run.mcap"
    return record_scripted_run(path, commands(), dt_s=DT, tick_ns=STEPS_PER_TICK * 1_000_000,
                               area_m2=AREA, resets=frozenset({RESET_AT}), prefix="/m")


def stepped(cmds: np.ndarray, reset_at: int) -> list[tuple[float, float, bool, float]]:
    """Independent expectation: HalfSarcomere.step per step, reset before tick reset_at."""
    hs = HalfSarcomere("thesis", 1160.0)
    out = []
    for k, (f_act, length) in enumerate(cmds):
        if k == reset_at:
            hs.reset()
        for _ in range(STEPS_PER_TICK):
            r = hs.step(DT, float(f_act), float(length))
        out.append((r.force * AREA, r.f_bound, r.slack, r.hs_length))
    return out


def run_cli(args: list[str], capsys) -> tuple[int, str, str]:
    capsys.readouterr()
    rc = xbridge(["replay", *args])
    out, err = capsys.readouterr()
    return rc, out, err


def test_round_trip_is_bit_identical_and_honours_resets(run_path, tmp_path, capsys) -> None:
    rc, out, err = run_cli([str(run_path), "--verify", "-o", str(tmp_path / "o.csv")], capsys)
    assert rc == 0 and err == "", err
    assert "verify: OK, bit-identical" in out
    assert f"{N_TICKS * STEPS_PER_TICK} steps" in out
    with open(tmp_path / "o.csv") as fp:
        rows = list(csv.DictReader(fp))
    assert len(rows) == N_TICKS
    want = stepped(commands(), RESET_AT)
    got = [(float(r["force"]), float(r["bound_fraction"]), r["slack"] == "1",
            float(r["hs_length_nm"])) for r in rows]
    assert got == want  # exact floats through the CSV (17 significant digits)
    assert [r["reset_flag"] for r in rows].count("1") == 2
    assert any(g[2] for g in got) and max(g[0] for g in got) > 0.5 * AREA * 1.62e5
    # after the reset the run starts again from rest: same outputs as the first ticks
    # under the same commands would give from rest
    again = stepped(commands()[RESET_AT:], 0)
    assert got[RESET_AT:] == again
    # without honouring the reset flag the outputs differ (the check above has teeth)
    assert stepped(commands(), -1)[RESET_AT:] != got[RESET_AT:]


def test_mcap_output_is_a_replayable_recording(run_path, tmp_path, capsys) -> None:
    out = tmp_path / "resim.mcap"
    rc, text, _ = run_cli([str(run_path), "-o", str(out)], capsys)
    assert rc == 0 and f"wrote {out}" in text
    a, b = read_recording(run_path), read_recording(out)
    assert b.types == a.types and not b.truncated
    for topic in a.types:
        if topic.endswith("/applied"):  # unused commands are NaN (NaN != NaN)
            assert np.array_equal(a.values(topic), b.values(topic), equal_nan=True)
            continue
        assert b.messages[topic] == a.messages[topic], topic
    assert b.metadata["xbridge"]["replayed_from"] == str(run_path)
    rc, text, _ = run_cli([str(out), "--verify"], capsys)
    assert rc == 0 and "bit-identical" in text


def rewrite(rec, path: Path, *, drop=(), retype=None, meta=None, edit=None) -> Path:
    """Write ``rec`` again with the raw mcap writer (which allows what RecordingWriter
    refuses): drop channels, change types, replace metadata, edit (topic, i, t, v)."""
    from mcap.writer import Writer

    fp = open(path, "wb")
    w = Writer(fp)
    w.start(profile="ros2", library="test")
    for name, data in (rec.metadata if meta is None else meta).items():
        if name != "rosbag2":
            w.add_metadata(name, data)
    ids = {}
    for topic, msg_type in rec.types.items():
        if topic in drop:
            continue
        msg_type = (retype or {}).get(topic, msg_type)
        sid = w.register_schema(msg_type, "ros2msg", schema_text(msg_type).encode())
        ids[topic] = (w.register_channel(topic, "cdr", sid), ENC[msg_type])
    events = sorted((t, topic, i) for topic, msgs in rec.messages.items() if topic in ids
                    for i, (t, _) in enumerate(msgs))
    for t, topic, i in events:
        v = rec.messages[topic][i][1]
        if edit is not None:
            t, v = edit(topic, i, t, v)
        ch, enc = ids[topic]
        w.add_message(ch, t, enc(v), t)
    w.finish()
    fp.close()
    return path


def test_first_version_recordings_still_replay(run_path, tmp_path, capsys) -> None:
    """A recording of the first format (six applied fields, no driver configuration, the
    flat HalfSarcomere start state) replays as length mode, bit-identically."""
    import json

    rec = read_recording(run_path)
    meta = {k: dict(v) for k, v in rec.metadata.items()}
    x = meta["xbridge"]
    for key in ("driver_config_json", "mode", "activation_input", "spindle_enabled",
                "start_state_kind"):
        del x[key]
    x["applied_fields"] = json.dumps(["first_step", "n_steps", "f_act", "cmd_length_nm",
                                      "reset_flag", "cross_section_area_m2"])
    state = HalfSarcomere("thesis", 1160.0).get_state()
    x["start_state_json"] = json.dumps({k: v.tolist() if hasattr(v, "tolist") else v
                                        for k, v in state.items()})
    old = rewrite(rec, tmp_path / "v1.mcap", meta=meta, edit=lambda tp, i, t, v: (
        t, v[:6] if tp == "/m/muscle/applied" else v))
    assert read_recording(old).values("/m/muscle/applied").shape == (N_TICKS, 6)
    rc, out, err = run_cli([str(old), "--verify"], capsys)
    assert rc == 0 and "verify: OK, bit-identical" in out, (out, err)
    _, info, result = replay_file(old)
    assert info.start_state_kind == "half_sarcomere" and info.driver_config.mode == "length"
    assert list(result.force) == [w[0] for w in stepped(commands(), RESET_AT)]


def test_verify_reports_the_largest_deviation(run_path, tmp_path, capsys) -> None:
    rec = read_recording(run_path)
    bad = rewrite(rec, tmp_path / "tampered.mcap", edit=lambda topic, i, t, v: (
        t, v * (1 + 1e-9) if topic == "/m/force" and i == 123 else v))
    rc, out, _ = run_cli([str(bad), "--verify"], capsys)
    assert rc == 1 and "verify: FAILED" in out
    line = next(x for x in out.splitlines() if x.strip().startswith("force"))
    dev = abs(rec.messages["/m/force"][123][1]) * 1e-9
    assert "1 ticks differ" in line and f"{dev:.3g}" in line
    assert "hs_length" in out and out.count("bit-identical") == 3


@pytest.mark.skipif(not numba_available(), reason="needs numba")
def test_other_backend_agrees_to_rounding_only(run_path) -> None:
    rec, info, result = replay_file(run_path, verify_outputs=True)
    assert info.backend == result.backend == "numba"
    t, a = result.t_ns, result.applied
    other = resimulate(info, t, a, backend="numpy")
    devs = {d.output: d for d in verify(rec, info, other)[0]}
    assert devs["force"].mismatches > 0  # not bit-identical across backends ...
    assert devs["force"].max_abs < 1e-9 * np.max(np.abs(result.force))  # ... but close
    assert devs["slack"].mismatches == 0


def first_chunk_data(data: bytes) -> int:
    """Offset of the first chunk's (compressed) records in MCAP bytes."""
    import struct

    off = 8
    while True:
        opcode, length = struct.unpack_from("<BQ", data, off)
        if opcode == 0x06:
            clen = struct.unpack_from("<I", data, off + 9 + 28)[0]
            return off + 9 + 32 + clen + 8
        off += 9 + length


def test_bad_files_give_one_line_errors(run_path, tmp_path, capsys) -> None:
    rec = read_recording(run_path)
    data = run_path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    flipped = bytearray(data)
    flipped[first_chunk_data(data) + 20] ^= 0xFF  # inside compressed messages: CRC/zstd error
    corrupt = tmp_path / "corrupt.mcap"
    corrupt.write_bytes(bytes(flipped))
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"hello, this is not mcap\n" * 10)
    meta_only = {k: v for k, v in rec.metadata.items() if k != "xbridge"}
    cases = {
        "missing": (tmp_path / "nope.mcap", "no such recording"),
        "garbage": (garbage, "not an MCAP file"),
        "truncated": (cut, "is truncated .*--allow-truncated"),
        "corrupt": (corrupt, "corrupt"),
        "no applied": (rewrite(rec, tmp_path / "a.mcap", drop={"/m/muscle/applied"}),
                       "no channel '/m/muscle/applied'"),
        "no output": (rewrite(rec, tmp_path / "b.mcap", drop={"/m/hs_length"}),
                      "no channel '/m/hs_length'"),
        "wrong type": (rewrite(rec, tmp_path / "c.mcap", retype={"/m/slack": FLOAT64},
                               edit=lambda tp, i, t, v: (t, float(v) if tp == "/m/slack"
                                                         else v)),
                       "'/m/slack' .* has type std_msgs/msg/Float64, expected std_msgs/msg/Bool"),
        "backwards": (rewrite(rec, tmp_path / "d.mcap", edit=lambda tp, i, t, v: (
            t - 10**9 if tp == "/m/force" and i == 50 else t, v)), "log time goes backwards"),
        "not xbridge": (rewrite(rec, tmp_path / "e.mcap", meta=meta_only),
                        "not an xbridge recording"),
        "gap": (rewrite(rec, tmp_path / "f.mcap", edit=lambda tp, i, t, v: (
            t, (v[0] + 1,) + v[1:] if tp == "/m/muscle/applied" and i == 40 else v)),
                "starts at step 201, expected 200"),
    }
    import re
    for name, (path, pattern) in cases.items():
        rc, out, err = run_cli([str(path), "--verify"], capsys)
        assert rc == 2, (name, out, err)
        assert err.count("\n") == 1 and err.startswith("xbridge replay: error: "), (name, err)
        assert re.search(pattern, err), (name, err)
        assert "Traceback" not in err
    # the readable part of a truncated file still replays exactly, on request
    rc, out, _ = run_cli([str(cut), "--verify", "--allow-truncated"], capsys)
    assert rc == 0 and "truncated recording" in out and "bit-identical" in out
    # and the installed command behaves the same (exit 2, one line, no traceback)
    exe = installed_executable("xbridge")
    r = subprocess.run([exe, "replay", str(corrupt)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "corrupt" in r.stderr


# ------------------------------------------------- platforms: bit-identity or tolerance
def _with_platform(rec, path: Path, platform_json: str | None, edit=None) -> Path:
    """``rec`` rewritten with its stored platform fingerprint replaced (None: removed)."""
    meta = {k: dict(v) for k, v in rec.metadata.items()}
    if platform_json is None:
        meta["xbridge"].pop(PLATFORM_KEY)
    else:
        meta["xbridge"][PLATFORM_KEY] = platform_json
    return rewrite(rec, path, meta=meta, edit=edit)


def _scaled_force(factor: float, i: int = 123):
    return lambda topic, k, t, v: (t, v * factor if topic == "/m/force" and k == i else v)


def test_a_recording_stores_this_platform_and_verifies_bit_identically(run_path, capsys):
    rec = read_recording(run_path)
    stored = json.loads(rec.metadata["xbridge"][PLATFORM_KEY])
    backend = rec.metadata["xbridge"]["backend"]
    assert stored == platform_fingerprint(backend)
    assert {"machine", "python", "numpy", "numpy_cpu_features"} <= set(stored)
    assert ("llvm_cpu" in stored) == (backend == "numba")
    rc, out, _ = run_cli([str(run_path), "--verify"], capsys)
    assert rc == 0 and "verify: OK, bit-identical (recorded on this platform)" in out


def test_another_platform_is_compared_within_the_tolerance(run_path, tmp_path, capsys):
    rec = read_recording(run_path)
    other = dict(json.loads(rec.metadata["xbridge"][PLATFORM_KEY]),
                 numpy="1.26.4", numpy_cpu_features=["SSE", "SSE2", "AVX512F"])
    force = np.array([v for _, v in rec.messages["/m/force"]])
    span = float(force.max() - force.min())
    # a deviation of 1e-12 of the force's range: within the default 1e-9
    small = 1.0 + 1e-12 * span / abs(force[123])
    near = _with_platform(rec, tmp_path / "near.mcap", json.dumps(other), _scaled_force(small))
    rc, out, _ = run_cli([str(near), "--verify"], capsys)
    first = out.splitlines()[1]
    assert rc == 0, out
    assert first.startswith("verify: OK, recorded on another platform (")
    assert "numpy 1.26.4 (here" in first and "AVX512F" in first
    assert "within 1e-09 of each output's range (largest" in first and "force" in first
    # --exact asks for bit-identity anyway; a tighter --rtol fails it too
    rc, out, _ = run_cli([str(near), "--verify", "--exact"], capsys)
    assert rc == 1 and "bit-identity is required: 1 output values differ" in out
    rc, out, _ = run_cli([str(near), "--verify", "--rtol", "1e-13"], capsys)
    assert rc == 1 and "beyond 1e-13 of the output's range: force deviates by" in out
    # 1e-6 of the range is beyond the default: exit 1 with the largest deviation
    big = 1.0 + 1e-6 * span / abs(force[123])
    far = _with_platform(rec, tmp_path / "far.mcap", json.dumps(other), _scaled_force(big))
    rc, out, _ = run_cli([str(far), "--verify"], capsys)
    line = out.splitlines()[1]
    assert rc == 1 and line.startswith("verify: FAILED, recorded on another platform")
    rel = float(line.split("force deviates by ")[1].split()[0])
    assert rel == pytest.approx(1e-6, rel=1e-3)
    # the same tiny deviation on this platform fails: bit-identity holds here
    here = _with_platform(rec, tmp_path / "here.mcap", rec.metadata["xbridge"][PLATFORM_KEY],
                          _scaled_force(small))
    rc, out, _ = run_cli([str(here), "--verify"], capsys)
    assert rc == 1 and "recorded on this platform, so bit-identity is required" in out


def test_a_recording_without_fingerprint_is_platform_unknown(run_path, tmp_path, capsys):
    rec = read_recording(run_path)
    old = _with_platform(rec, tmp_path / "old.mcap", None)
    rc, out, _ = run_cli([str(old), "--verify"], capsys)
    assert rc == 0 and ("verify: OK, bit-identical (platform unknown, recorded without a "
                        "fingerprint)") in out
    near = _with_platform(rec, tmp_path / "near.mcap", None, _scaled_force(1.0 + 1e-14))
    rc, out, _ = run_cli([str(near), "--verify"], capsys)
    assert rc == 0 and ("verify: OK, platform unknown, recorded without a fingerprint: "
                        "within 1e-09") in out
    for bad in ("0", "-1e-9", "nan", "x"):
        with pytest.raises(SystemExit) as exc:
            xbridge(["replay", str(old), "--verify", "--rtol", bad])
        assert exc.value.code == 2
    assert "--rtol" in capsys.readouterr().err


@pytest.mark.skipif(not numba_available(), reason="needs numba")
def test_another_backend_is_another_platform(run_path, capsys) -> None:
    rc, out, _ = run_cli([str(run_path), "--verify", "--backend", "numpy"], capsys)
    first = out.splitlines()[1]
    assert rc == 0 and first.startswith("verify: OK, recorded on another platform (backend")
    assert "within 1e-09" in first


def test_judge_counts_slack_flips_but_fails_a_moved_output() -> None:
    from xbridge_ros.replay import Deviation
    from xbridge_ros.replay.verdict import PlatformMatch, judge

    other = PlatformMatch("other", "numpy 1 (here 2)", {}, {})
    flips = [Deviation("force", 10, 1e-13, 3, 1e5), Deviation("slack", 10, 2.0, 2)]
    v = judge(flips, other)
    assert v.ok and not v.exact and v.slack_flips == 2 and "2 slack-flag flips" in v.line
    moved = [Deviation("force", 10, 0.0, 0, 1e5), Deviation("hs_length", 10, 1e-6, 4, 100.0)]
    v = judge(moved, other)
    assert not v.ok and v.worst_output == "hs_length" and v.worst_relative == 1e-8
    const = [Deviation("bound_fraction", 10, 1e-15, 1, 0.0)]  # a constant output moved
    assert not judge(const, other).ok
    assert judge(const, PlatformMatch("same", "", {}, {})).exact
