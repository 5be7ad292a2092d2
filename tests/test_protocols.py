"""Tests of the protocol language (xbridge_ros.core.protocols)."""

import numpy as np
import pytest

from xbridge_ros.core.protocol_io import ProtocolError
from xbridge_ros.core.protocols import (
    ProtocolSpecError,
    evaluate_expression,
    expand,
    list_protocols,
    load_protocol,
    spec_from_dict,
)
from xbridge_ros.experiments.thesis import EXPERIMENTS


def base(**changes):
    d = {
        "dt_s": 0.001,
        "initial_length_nm": 1160,
        "segments": [
            {"name": "hold", "duration_s": 0.01, "f_act": 1.0},
            {"name": "ramp", "duration_s": 0.004, "ramp_to_nm": 1164},
        ],
    }
    d.update(changes)
    return d


# ------------------------------------------------------------------ expressions
def test_expression_arithmetic_and_names():
    assert evaluate_expression("1392 + v * L0 * 0.05 / 2", {"v": -8, "L0": 1160}) == \
        pytest.approx(1392 - 232)
    assert evaluate_expression("max(1, 2) - abs(-3) + 2 ** 3 % 5", {}) == 2 - 3 + 3
    assert evaluate_expression(7, {}) == 7.0


@pytest.mark.parametrize("text, message", [
    ("__import__('os')", "not allowed"),
    ("x.y", "not allowed"),
    ("open('f')", "not allowed"),
    ("q + 1", "unknown name 'q'"),
    ("1 +", "not a valid expression"),
    ("1 / 0", "cannot be evaluated"),
    ("10 ** 1000", "power too large"),
    ("'a'", "only numbers"),
    ("[1, 2]", "not allowed"),
])
def test_expression_rejects(text, message):
    with pytest.raises(ProtocolSpecError, match=message):
        evaluate_expression(text, {"x": 1.0}, "here")


def test_expression_rejects_bool_and_other_types():
    with pytest.raises(ProtocolSpecError, match="boolean"):
        evaluate_expression(True, {})
    with pytest.raises(ProtocolSpecError, match="expected a number"):
        evaluate_expression([1], {})


# --------------------------------------------------------------------- segments
def test_segments_sampling_hold_ramp_velocity_step():
    spec = spec_from_dict(base(segments=[
        {"name": "a", "duration_s": 0.003, "f_act": 0.0, "f_act_end": 1.0},
        {"name": "b", "duration_s": 0.004, "ramp_to_nm": 1164},
        {"name": "c", "duration_s": 0.002, "velocity_nm_per_s": -1000},
        {"name": "d", "duration_s": 0.002, "length_nm": 1100},
        {"name": "e", "duration_s": 0.0},
        {"name": "f", "duration_s": 0.001},
    ]))
    dt, t, fa, cmd, labels = expand(spec)
    assert dt == 0.001 and labels == ["protocol"]
    np.testing.assert_allclose(fa[:, 0], [1 / 3, 2 / 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1])
    np.testing.assert_allclose(
        cmd[:, 0], [1160, 1160, 1160, 1161, 1162, 1163, 1164, 1163, 1162, 1100, 1100, 1100])
    np.testing.assert_allclose(t, (np.arange(12) + 1) * 0.001)
    e = expand(spec)
    assert e.span(0, "e").n_steps == 0
    assert e.row_at(0, "b", 1.0) == 6 and e.row_at(0, "b", 0.5) == 4
    assert e.row_at(0, "b", 0.0) == 2


def test_sweep_product_and_linspace_dedup_and_t0():
    spec = spec_from_dict(base(
        sweep={"a": [1.0, 0.5], "d": [{"linspace": [0, 2, 3]}, 1, 2.0, 3]},
        segments=[{"name": "hold", "duration_s": 0.002, "f_act": "a"},
                  {"name": "ramp", "duration_s": 0.004, "velocity_nm_per_s": "d * 1000"}],
        t0={"segment": "ramp", "at": "mid"}))
    e = expand(spec)
    assert e.n_variants == 8
    assert e.values[0] == {"a": 1.0, "d": 0.0} and e.values[-1] == {"a": 0.5, "d": 3.0}
    assert e.labels[1] == "a=1, d=1"
    np.testing.assert_allclose(e.f_act[0], [1, 1, 1, 1, .5, .5, .5, .5])
    np.testing.assert_allclose(e.cmd_length[-1], 1160 + 4 * np.array([0, 1, 2, 3] * 2))
    assert e.t0_s == pytest.approx(0.004)
    assert e.t[e.row_at(0, "ramp", 0.5)] == pytest.approx(0.0)


def test_padding_and_variant_unpadded():
    spec = spec_from_dict(base(
        sweep={"n": [1, 3]},
        segments=[{"name": "hold", "duration_s": "n * 0.001", "f_act": 0.5},
                  {"name": "up", "duration_s": 0.002, "ramp_to_nm": 1170}]))
    e = expand(spec)
    assert list(e.n_steps) == [3, 5]
    assert e.f_act.shape == (5, 2)
    np.testing.assert_allclose(e.cmd_length[:, 0], [1160, 1165, 1170, 1170, 1170])
    t, fa, cmd = e.variant(0)
    assert t.shape == fa.shape == cmd.shape == (3,)


def test_params_overrides_and_quick():
    spec = spec_from_dict(base(
        params={"preset": "thesis", "passive_offset_N_per_m2": "P", "min_length_nm": 400},
        vars={"P": 1000, "hold_s": 0.01},
        sweep={"x": [1, 2, 3]},
        quick={"vars": {"hold_s": 0.002}, "sweep": {"x": [2]}},
        segments=[{"name": "hold", "duration_s": "hold_s", "f_act": 1}]), quick=True)
    e = expand(spec)
    assert e.n_variants == 1 and e.values[0] == {"x": 2.0}
    assert e.f_act.shape == (2, 1)
    assert e.params[0].passive_offset_N_per_m2 == 1000 and e.params[0].min_length_nm == 400


def test_scale_shortens_only_settle_segments():
    spec = spec_from_dict(base(segments=[
        {"name": "s", "duration_s": 0.01, "f_act": 1, "settle": True},
        {"name": "h", "duration_s": 0.01}]))
    e = expand(spec, scale=0.2)
    assert e.span(0, "s").n_steps == 2 and e.span(0, "h").n_steps == 10


# ------------------------------------------------------------------------ errors
@pytest.mark.parametrize("changes, message", [
    ({"bogus": 1}, "unknown key"),
    ({"segments": []}, "non-empty list"),
    ({"segments": [{"duration_s": 1}]}, "must set f_act"),
    ({"segments": [{"duration_s": 0.1, "f_act": 1, "hold": True, "ramp_to_nm": 3}]},
     "at most one"),
    ({"segments": [{"duration_s": 0.1, "f_act": 2}]}, r"f_act=2.0 must be in \[0, 1\]"),
    ({"segments": [{"duration_s": -1, "f_act": 1}]}, "must be >= 0"),
    ({"segments": [{"duration_s": 0.0001, "f_act": 1}]}, "shorter than half a step"),
    ({"segments": [{"duration_s": 0.1, "f_act": 1, "velocity_nm_per_s": -1e5}]},
     "lengths must be > 0"),
    ({"segments": [{"duration_s": 0.1, "f_act": 1, "speed": 3}]}, "unknown key"),
    ({"segments": [{"name": "a", "duration_s": 0.1, "f_act": 1},
                   {"name": "a", "duration_s": 0.1}]}, "duplicate segment name"),
    ({"params": {"k_cb_N_per_m": -1}}, "must be > 0"),
    ({"params": {"no_such": 1}}, "unknown parameter"),
    ({"sweep": {"x": [{"linspace": [0, 1]}]}}, "linspace needs"),
    ({"sweep": {"x": [{"range": [0, 1, 2]}]}}, "linspace"),
    ({"sweep": {"1x": [1]}}, "not an identifier"),
    ({"vars": {"x": 1}, "sweep": {"x": [1]}}, "both in sweep and vars"),
    ({"t0": {"segment": "nope"}}, "no segment named 'nope'"),
    ({"readout": [{"name": "f", "quantity": "forse", "segment": "hold"}]}, "quantity 'forse'"),
    ({"readout": [{"name": "f", "quantity": "force", "segment": "x"}]}, "no segment named"),
    ({"readout": [{"name": "f", "quantity": "force", "segment": "hold", "at": 2}]},
     r"in \[0, 1\]"),
    ({"quick": {"vars": {"zz": 1}}}, "undefined vars"),
    ({"dt_s": 0}, "must be > 0"),
])
def test_bad_protocols_give_clear_errors(changes, message):
    d = base(**changes)
    with pytest.raises(ProtocolSpecError, match=message):
        spec_from_dict(d, source="bad.yaml", quick=True)


def test_missing_required_key_and_t0_that_moves():
    d = base()
    del d["initial_length_nm"]
    with pytest.raises(ProtocolSpecError, match="missing required key 'initial_length_nm'"):
        spec_from_dict(d)
    with pytest.raises(ProtocolSpecError, match="t0 falls at different times"):
        spec_from_dict(base(sweep={"n": [1, 2]}, t0_segment="ramp",
                            segments=[{"name": "hold", "duration_s": "n * 0.001", "f_act": 1},
                                      {"name": "ramp", "duration_s": 0.002}]))


def test_file_errors(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("dt_s: [1,\n")
    with pytest.raises(ProtocolSpecError, match="not valid YAML"):
        load_protocol(p)
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ProtocolSpecError, match="must hold a mapping of keys to values"):
        load_protocol(p)
    with pytest.raises(ProtocolError, match="no protocol 'no_such_protocol'"):
        load_protocol("no_such_protocol")


def test_yaml_file_round_trip(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text("dt_s: 0.001\ninitial_length_nm: 1160\nsegments:\n"
                 "  - {duration_s: 0.005, f_act: 1, velocity_nm_per_s: '-2 * 100'}\n")
    spec = load_protocol(p)
    assert spec.name == "mine"
    np.testing.assert_allclose(expand(spec).cmd_length[:, 0], 1160 - 0.2 * np.arange(1, 6))


# ------------------------------------------------------------- shipped protocols
def test_every_shipped_protocol_loads_and_expands():
    names = list_protocols()
    assert set(EXPERIMENTS) | {"demo"} <= set(names)
    for name in names:
        for quick in (False, True):
            spec = load_protocol(name, quick=quick)
            e = expand(spec)
            assert e.f_act.shape == e.cmd_length.shape == (e.t.size, e.n_variants)
            assert np.all((e.f_act >= 0) & (e.f_act <= 1)) and np.all(e.cmd_length > 0)
            assert spec.title, name


def test_demo_protocol_shape():
    e = expand(load_protocol("demo"))
    assert e.n_variants == 1
    assert 3.0 <= e.n_steps[0] * e.dt_s <= 5.0
    assert e.f_act[0, 0] < 0.1 and e.f_act.max() == 1.0
    assert e.cmd_length.max() > 1160 and e.cmd_length[-1, 0] < e.cmd_length.max() - 10


def test_thesis_protocol_numbers():
    fv = expand(load_protocol("force_velocity"))
    vs = np.array([v["v_L0_per_s"] for v in fv.values])
    assert vs.min() == -8 and vs.max() == 8
    for i in range(fv.n_variants):
        assert fv.cmd_length[fv.row_at(i, "ramp", 0.5), i] == pytest.approx(1392.0)
        assert fv.span(i, "ramp").n_steps == 50
    rv = expand(load_protocol("ramp_hold_velocity"))
    ends = [rv.cmd_length[rv.row_at(i, "stretch", 1.0), i] for i in range(rv.n_variants)]
    np.testing.assert_allclose(ends, np.linspace(1180, 1360, 10))
    rl = expand(load_protocol("ramp_hold_length"))
    assert rl.n_variants == 10
    for i in range(rl.n_variants):
        assert rl.cmd_length[rl.row_at(i, "stretch", 1.0), i] == pytest.approx(1360)
    h = expand(load_protocol("history"))
    assert sorted(v["rest_s"] for v in h.values) == list(range(11))
    fl = load_protocol("force_length")
    assert expand(fl).params[0].min_length_nm < 620
