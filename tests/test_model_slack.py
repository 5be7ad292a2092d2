"""MODEL_SPEC "Slack": the force tolerance and the unloaded (nothing bound) rule.

* ``force_tolerance_N_per_m2`` (default 1e-6 N m^-2): a total force of at most this
  magnitude counts as zero, so L_zero is the current length and no root is searched;
* ``slack_min_bound_fraction`` (default 1e-9): below it, with no passive force over the
  step's lengths, the half-sarcomere is unloaded and follows the command.

Both 0 give the model from before these rules: tests/test_kernels.py holds both backends to
the golden file within its tolerance, and the numba backend is held bit for bit to digests
of its rules-off outputs where they are known for the running platform.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_kernels import _check, _protocol  # the golden-file helpers

from xbridge_ros.core import HalfSarcomere, HalfSarcomereBatch, HalfSarcomereParams, preset
from xbridge_ros.core.model import numba_available
from xbridge_ros.core.params import ParameterError
from xbridge_ros.core.platform_id import fingerprint_id
from xbridge_ros.core.protocols import expand, load_protocol

DT = 1e-3
L0 = 1160.0
BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not numba_available(), reason="numba is not installed"))]
OFF = HalfSarcomereParams.slack_rules_off()
FAST = "numba" if numba_available() else "numpy"
GOLDEN = np.load(Path(__file__).parent / "data" / "golden_model.npz")
COLUMNS = ("force", "force_active", "force_passive", "f_bound", "f_overlap", "hs_length",
           "slack")


# ------------------------------------------------------------------ parameters
def test_slack_rule_parameters_have_spec_defaults_and_round_trip(tmp_path):
    p = preset("thesis")
    assert p.force_tolerance_N_per_m2 == 1e-6 and p.slack_min_bound_fraction == 1e-9
    q = p.replace(force_tolerance_N_per_m2=2.5e-7, slack_min_bound_fraction=0.0)
    d = q.to_dict()
    assert d["force_tolerance_N_per_m2"] == 2.5e-7 and d["slack_min_bound_fraction"] == 0.0
    assert HalfSarcomereParams.from_dict(d) == q
    assert HalfSarcomereParams.from_json(q.to_json()) == q
    q.to_yaml(tmp_path / "p.yaml")
    assert HalfSarcomereParams.from_yaml(tmp_path / "p.yaml") == q
    assert yaml.safe_load((tmp_path / "p.yaml").read_text())["force_tolerance_N_per_m2"] \
        == 2.5e-7
    # integers are numbers too; a record without the keys gets the defaults, or, pinned
    # as old records are, the rules off
    assert HalfSarcomereParams.from_dict({"slack_min_bound_fraction": 0}) \
        .slack_min_bound_fraction == 0.0
    old = {k: v for k, v in p.to_dict().items() if k not in OFF}
    assert HalfSarcomereParams.from_dict(old) == p
    pinned = HalfSarcomereParams.from_dict({**OFF, **old})
    assert pinned.force_tolerance_N_per_m2 == 0.0 and pinned.slack_min_bound_fraction == 0.0
    assert p.slack_only_when_shortened is True and pinned.slack_only_when_shortened is False
    r = p.replace(slack_only_when_shortened=False)
    assert HalfSarcomereParams.from_json(r.to_json()) == r
    r.to_yaml(tmp_path / "r.yaml")
    assert HalfSarcomereParams.from_yaml(tmp_path / "r.yaml") == r


@pytest.mark.parametrize("changes, message", [
    ({"force_tolerance_N_per_m2": -1e-9}, "force_tolerance_N_per_m2=-1e-09 must be >= 0"),
    ({"force_tolerance_N_per_m2": float("nan")}, "force_tolerance_N_per_m2=nan is not finite"),
    ({"force_tolerance_N_per_m2": "1e-6"}, "force_tolerance_N_per_m2='1e-6' is not a number"),
    ({"slack_min_bound_fraction": -1e-12}, "slack_min_bound_fraction=-1e-12 must be in"),
    ({"slack_min_bound_fraction": 1.5}, "slack_min_bound_fraction=1.5 must be in"),
    ({"slack_min_bound_fraction": True}, "slack_min_bound_fraction=True is not a number"),
    ({"slack_only_when_shortened": 1}, "slack_only_when_shortened=1 is not true or false"),
    ({"slack_only_when_shortened": "yes"},
     "slack_only_when_shortened='yes' is not true or false"),
])
def test_bad_slack_rule_parameters_are_refused_by_name(changes, message):
    with pytest.raises(ParameterError, match=message):
        preset("thesis").replace(**changes)


# ------------------------------------------------------- rules off: the old model
#: sha256 (first 32 hex digits) of every output column and the final distribution of the
#: golden protocols on the numba backend with the rules off, per platform
#: (:func:`~xbridge_ros.core.platform_id.fingerprint_id`: numba's code and so its last
#: bits are the host processor's). ``origin``: made with the code before the rules (commit
#: d38c89b) on the machine of the golden file, whose fingerprint was not stored; the
#: others with later code on the named machine, after the tolerance check below and the
#: origin digests had shown the rules-off path unchanged.
RULES_OFF_DIGESTS = {
    "origin": {
        "fast_shortening": "b7c54d27d58a0445ffcb028141819b4c",
        "history": "0eabdb056dd3ca9b84112cd7d336e3c6",
        "isometric": "549dec0214fc359b062a592dbdca62f7",
        "min_length": "2d9f2a89a0ff5be9fae1e7346b349c22",
        "mixed_random": "7fa029714a10bc7264a091e0116620e9",
        "small_steps": "0275c456ef049939d1db958a79963fca",
        "stretch": "6cf3aa10e45d93cef95347bda75575fd",
    },
    "13cd68fbb1a4": {  # AMD EPYC (znver3, AVX2, no AVX-512), numba 0.68.1, numpy 2.4.6
        "fast_shortening": "d5a4c70043a807ea6af0ba7b22868916",
        "history": "ff90e55b66c8a14c5de819e0186ea103",
        "isometric": "d1028d14cb0f2c786faaf9a9b2f559d4",
        "min_length": "70926fcaa9ca1ab54a29a30043e4e046",
        "mixed_random": "f42f16edb1819795fb7593f80f9b7357",
        "small_steps": "5b49073b70582de36ee8c9ea96054fde",
        "stretch": "3f72a7a2f3316795920018d4224052ca",
    },
}


def _rules_off_numba(name: str):
    params = [HalfSarcomereParams.from_dict({**json.loads(s), **OFF})
              for s in GOLDEN[f"{name}/params"]]
    b = HalfSarcomereBatch(params, initial_length_nm=GOLDEN[f"{name}/initial_length"],
                           backend="numba")
    out = b.run(float(GOLDEN[f"{name}/dt"]), GOLDEN[f"{name}/f_act"], GOLDEN[f"{name}/cmd"])
    return params, out, b


@pytest.mark.skipif(not numba_available(), reason="numba is not installed")
def test_rules_off_numba_reproduces_the_model_from_before_the_rules():
    # on every platform: the golden file (the numpy model before the rules) within the
    # golden tolerance of tests/test_kernels.py; where this platform's digests are known,
    # bit for bit
    digests = RULES_OFF_DIGESTS.get(fingerprint_id("numba"))
    for name in RULES_OFF_DIGESTS["origin"]:
        params, out, b = _rules_off_numba(name)
        _check(name, out, params)
        if digests is not None:
            h = hashlib.sha256()
            for c in COLUMNS:
                h.update(np.ascontiguousarray(out[c]).tobytes())
            h.update(b.bound_distribution.tobytes())
            assert h.hexdigest()[:32] == digests[name], name


# ------------------------------------------------------- the force tolerance
def _rounding_level_state(hs: HalfSarcomere, force_N_per_m2: float) -> None:
    """hs at rest at L0 but for heads of zero moment arm (x = -x_ps) and a few at
    x = -x_ps -+ 0.5 nm that make the total force force_N_per_m2 (tiny)."""
    state = hs.get_state()
    x = hs.x_nm
    p = hs.params
    n = np.zeros_like(x)
    i0 = int(np.argmin(np.abs(x + p.x_ps_nm)))
    n[i0] = 1e-3
    j = i0 + (1 if force_N_per_m2 > 0 else -1)
    n[j] = force_N_per_m2 / (p.force_per_nm_N_per_m2 * (x[j] + p.x_ps_nm))
    state["n"] = n[None, :]
    hs.set_state(state)
    assert hs.last.force == pytest.approx(force_N_per_m2, rel=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
def test_rounding_level_force_does_not_make_a_still_muscle_slack(backend):
    hs = HalfSarcomere(backend=backend)
    _rounding_level_state(hs, -7e-7)
    for _ in range(300):
        r = hs.step(DT, 0.0, L0)
        assert not r.slack and r.hs_length == L0
    assert abs(r.force) <= 1e-6 and r.f_bound > 1e-9
    # the rules off (the model before them): the same state creeps longer, slack
    old = HalfSarcomere(preset("thesis").replace(**OFF), backend=backend)
    _rounding_level_state(old, -7e-7)
    r = old.step(DT, 0.0, L0)
    assert r.slack and r.hs_length > L0


@pytest.mark.parametrize("backend", BACKENDS)
def test_force_within_tolerance_at_a_shorter_command_is_slack_at_the_current_length(
        backend):
    # |F| <= tolerance counts as zero: L_zero is the current length, so a shorter
    # command makes the step slack (the bridges bear nothing to follow it with)
    hs = HalfSarcomere(backend=backend)
    _rounding_level_state(hs, 5e-7)
    r = hs.step(DT, 0.0, L0 - 2.0)
    assert r.slack and L0 - 2.0 < r.hs_length <= L0
    assert r.hs_length == pytest.approx(L0, abs=1e-9)


# ------------------------------------------------------- the unloaded rule
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("long_nm", [1935.0, 2000.0])
def test_recovers_after_a_command_beyond_filament_overlap(backend, long_nm):
    # issue 17: thesis preset (no passive force), one command at or beyond 1935 nm, then
    # shorter ones: the half-sarcomere used to stay slack at the long length for ever
    hs = HalfSarcomere(backend=backend)
    for _ in range(300):
        hs.step(DT, 1.0, L0)
    r = hs.step(DT, 1.0, long_nm)  # every bound head is carried off the grid
    assert r.hs_length == long_nm and r.f_bound == 0.0 and r.force == 0.0
    # held there active (no overlap: nothing attaches), brought back inactive, then a
    # step to L0 and an active isometric hold
    protocol = ([(1.0, long_nm)] * 50
                + [(0.0, float(c)) for c in np.linspace(long_nm - 5.0, 1300.0, 100)]
                + [(1.0, L0)] * 700)
    for a, c in protocol:
        r = hs.step(DT, a, c)
        assert not r.slack and r.hs_length == c
    assert r.force == pytest.approx(1.62e5, rel=0.01) and r.f_bound > 0.95
    # the rules off: stuck at the long length
    old = HalfSarcomere(preset("thesis").replace(**OFF), backend=backend)
    for _ in range(300):
        old.step(DT, 1.0, L0)
    old.step(DT, 1.0, long_nm)
    for a, c in protocol:
        r = old.step(DT, a, c)
    assert r.slack and r.hs_length == long_nm and r.force == 0.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_passive_force_keeps_the_slack_rule_where_it_bears_force(backend):
    # thesis_passive at rest: nothing bound, but passive force at the start length, so a
    # shorter command still falls slack at the passive slack length (not unloaded) ...
    hp = HalfSarcomere("thesis_passive", backend=backend)
    r = hp.step(DT, 0.0, 1000.0)
    assert r.slack and r.hs_length == pytest.approx(1050.0, abs=1e-6)
    # ... and below it (no passive force over the step's lengths) it is unloaded
    r = hp.step(DT, 0.0, 1000.0)
    assert not r.slack and r.hs_length == 1000.0 and r.force == 0.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_inactive_still_muscle_is_never_slack(backend):
    # docs/figures/demo.png: after the demo's relax segment the inactive muscle is held
    # at its constant 1240 nm command. The heads left from the release (x in -6..-3 nm,
    # detaching at 3 s^-1) outlive the others, so from ~1.3 s the bridge force is truly
    # negative (-2e-3 N m^-2 at f_bound ~3e-4: kinetics, not rounding). The thesis's slack
    # comes from shortening ("when the muscle is shortened too quickly"), so a held
    # muscle bears that force at its command: never slack, never off its command.
    ex = expand(load_protocol("demo"))
    T = 7000
    tail_cmd = float(ex.variant(0)[2][-1])
    out, fb_before = _demo_tail(ex.params[0], backend, T, tail_cmd)
    assert not out["slack"].any()
    assert np.all(out["hs_length"] == tail_cmd)
    negative = out["force"] < -1e-6  # the case: real negative force with heads bound
    assert np.any(negative & (fb_before > 1e-5))
    # the onset rule off (tolerance and unloaded rule on): slack for seconds, lengthening
    # ahead of the command while heads stay bound, until the unloaded rule returns it
    onset_off = ex.params[0].replace(slack_only_when_shortened=False)
    old, fb_old = _demo_tail(onset_off, backend, T, tail_cmd)
    assert old["slack"].sum() > 1000 and old["hs_length"].max() > tail_cmd + 5.0
    assert np.all(old["hs_length"][fb_old < 1e-9] == tail_cmd)
    if backend == FAST:  # all rules off (one backend is enough): slack for ever
        old, _ = _demo_tail(ex.params[0].replace(**OFF), backend, T, tail_cmd)
        assert old["slack"][-1] and old["hs_length"][-1] > tail_cmd + 1.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_negative_force_makes_only_a_shortening_step_slack(backend):
    # one still muscle with a truly negative force (heads at x = -x_ps - 2 nm), then
    # three steps: held and lengthened by 0.1 nm stay on the command bearing the negative
    # force; shortened by 0.1 nm it falls slack (longer than the command, zero force)
    for dL, slack in ((0.0, False), (0.1, False), (-0.1, True)):
        hs = HalfSarcomere(backend=backend)
        state = hs.get_state()
        p = hs.params
        n = np.zeros_like(hs.x_nm)
        n[int(np.argmin(np.abs(hs.x_nm + p.x_ps_nm + 2.0)))] = 1e-3
        state["n"] = n[None, :]
        hs.set_state(state)
        assert hs.last.force < -1.0
        r = hs.step(DT, 0.0, L0 + dL)
        assert r.slack == slack, dL
        if slack:
            assert r.hs_length > L0 + dL and abs(r.force) < 1e-6
        else:
            assert r.hs_length == L0 + dL and r.force < -1.0


def _demo_tail(params, backend: str, T: int, tail_cmd: float):
    """The demo (on the fast backend), then T inactive steps at tail_cmd on backend:
    (outputs, f_bound before each tail step)."""
    ex = expand(load_protocol("demo"))
    _, fa, cmd = ex.variant(0)
    hs = HalfSarcomere(params, float(ex.initial_length_nm[0]), backend=FAST)
    hs.run(ex.dt_s, fa, cmd)
    tail = HalfSarcomere(params, backend=backend)
    tail.set_state(hs.get_state())
    fb_before = np.empty(T)
    fb_before[0] = tail.last.f_bound
    out = tail.run(ex.dt_s, np.zeros(T), np.full(T, tail_cmd))
    fb_before[1:] = out["f_bound"][:-1]
    return out, fb_before


# ------------------------------------------------- the golden results, rules on
def _unloaded_steps(params, out, L_init, cmd) -> np.ndarray:
    """(T, N): steps that start with f_bound below the threshold and no passive force
    up to max(previous length, target): MODEL_SPEC's unloaded steps."""
    T, N = cmd.shape
    fb_prev = np.vstack([np.zeros((1, N)), out["f_bound"][:-1]])
    L_prev = np.vstack([np.asarray(L_init, dtype=float)[None, :], out["hs_length"][:-1]])
    mask = np.zeros((T, N), dtype=bool)
    for i, p in enumerate(params):
        L_top = np.maximum(L_prev[:, i], np.maximum(cmd[:, i], p.min_length_nm))
        if p.passive_offset_N_per_m2 != 0.0:
            no_passive = np.zeros(T, dtype=bool)
        elif p.passive_mode == "off":
            no_passive = np.ones(T, dtype=bool)
        else:
            no_passive = L_top <= p.passive_slack_length_nm
        mask[:, i] = (fb_prev[:, i] < p.slack_min_bound_fraction) & no_passive
    return mask


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", sorted({k.split("/")[0] for k in GOLDEN.files}))
def test_golden_protocols_with_the_rules_on(name, backend):
    # every golden result stands with the default rules, to the golden tolerance, except
    # where nothing is bound: there the half-sarcomere now follows the command (only
    # mixed_random's cell 0, activation clipped to 0 with f_bound ~4e-48 when its
    # command drops at step 400: the old model fell slack and stayed at its length)
    params, dt, fa, cmd, L_init = _protocol(name, "defaults")
    assert all(p.force_tolerance_N_per_m2 == 1e-6 for p in params)
    out = HalfSarcomereBatch(params, initial_length_nm=L_init, backend=backend).run(
        dt, fa, cmd)
    unloaded = _unloaded_steps(params, out, L_init, cmd)
    target = np.maximum(cmd, np.array([p.min_length_nm for p in params])[None, :])
    assert np.all(out["hs_length"][unloaded] == target[unloaded])
    # from the first unloaded step that the old model took as slack, a cell's history
    # differs on purpose: compare the rest with the golden outputs
    changed = unloaded & (GOLDEN[f"{name}/hs_length"] != target)
    cells = np.flatnonzero(changed.any(axis=0))
    assert list(cells) == ([0] if name == "mixed_random" else [])
    keep = {c: out[c].copy() for c in COLUMNS}
    for i in cells:
        k0 = int(np.argmax(changed[:, i]))
        assert k0 >= 400 and not out["slack"][k0, i]
        for c in COLUMNS:
            keep[c][k0:, i] = GOLDEN[f"{name}/{c}"][k0:, i]
    _check(name, keep, params)
