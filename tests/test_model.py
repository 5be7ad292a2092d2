"""The half-sarcomere core against MODEL_SPEC and the thesis's results."""

from __future__ import annotations

import math

import numpy as np
import pytest

from xbridge_ros.core import (
    HalfSarcomere,
    HalfSarcomereBatch,
    HalfSarcomereParams,
    ModelInputError,
    ParameterError,
    preset,
)
from xbridge_ros.core.simulate import simulate

DT = 1e-3
L0 = 1160.0
F_ISO = 1.62e5  # MODEL_SPEC: steady isometric stress at L0, N m^-2


def steady_force(lengths, f_act, params=None, hold_s=1.5):
    """Total force after an isometric hold at each length (one batch)."""
    lengths = np.asarray(lengths, dtype=float)
    params = params or preset("thesis").replace(min_length_nm=400.0)
    b = HalfSarcomereBatch(params, lengths.size, initial_length_nm=lengths)
    for _ in range(int(hold_s / DT)):
        r = b.step(DT, f_act, lengths)
    return r


# ----------------------------------------------------------------- force-length
def test_zero_active_force_outside_the_overlap_range():
    r = steady_force([500.0, 600.0, 620.0, 630.0, 1925.0, 1935.0, 1940.0, 2000.0], 1.0)
    assert np.all(r.force[[0, 1, 2, 5, 6, 7]] == 0.0)
    assert np.all(r.f_bound[[0, 1, 2, 5, 6, 7]] == 0.0)
    assert r.force[3] > 1e3 and r.force[4] > 1e3


def test_plateau_between_1120_and_1200_nm():
    r = steady_force([1100.0, 1120.0, 1140.0, 1160.0, 1180.0, 1200.0, 1220.0], 1.0)
    plateau = r.force[1:6]
    assert np.ptp(plateau) <= 1e-9 * plateau.max()
    assert r.force[0] < 0.99 * plateau.max()
    assert r.force[6] < 0.99 * plateau.max()


def test_ascending_limb_is_47_percent_steeper_than_descending():
    r = steady_force([800.0, 1000.0, 1400.0, 1800.0], 1.0)
    ascending = (r.force[1] - r.force[0]) / 200.0
    descending = (r.force[2] - r.force[3]) / 400.0
    assert ascending / descending == pytest.approx(1.47, rel=0.005)


def test_half_activation_halves_force_across_the_curve():
    lengths = [700.0, 900.0, 1100.0, 1160.0, 1300.0, 1500.0, 1800.0]
    full = steady_force(lengths, 1.0)
    half = steady_force(lengths, 0.5)
    np.testing.assert_allclose(half.force / full.force, 0.5, rtol=1e-6)


def test_steady_isometric_force_and_bound_fraction_at_L0():
    r = steady_force([L0], 1.0, params=preset("thesis"), hold_s=2.0)
    assert r.force[0] == pytest.approx(F_ISO, rel=0.01)
    assert r.f_bound[0] == pytest.approx(0.974, abs=0.001)
    assert not r.slack[0]


def test_isometric_force_settles_within_one_second():
    hs = HalfSarcomere()
    forces = [hs.step(DT, 1.0, L0).force for _ in range(3000)]
    assert forces[999] == pytest.approx(forces[-1], rel=0.01)


# ------------------------------------------------------------------ transients
@pytest.mark.parametrize("step_nm", [1.0, 2.0, 3.0, 4.0, 5.0])
def test_small_steps_are_elastic_then_recover(step_nm):
    # the thesis runs these with a constant passive force so the 5 nm step's
    # negative bridge force does not make the model slack (MODEL_SPEC, Slack)
    p = preset("thesis").replace(passive_offset_N_per_m2=5e4)
    hs = HalfSarcomere(p)
    for _ in range(3000):
        before = hs.step(DT, 1.0, L0)
    during = hs.step(DT, 1.0, L0 - step_nm)
    assert not during.slack
    assert during.f_bound == pytest.approx(before.f_bound, abs=1e-6)
    drop_per_nm = (before.force_active - during.force_active) / step_nm
    expected = p.force_per_nm_N_per_m2 * p.compliance_factor * before.f_bound
    assert drop_per_nm == pytest.approx(expected, rel=0.01)
    after = [hs.step(DT, 1.0, L0 - step_nm).force_active for _ in range(1000)]
    # a rapid early recovery, then a gradual approach to the isometric force
    assert after[49] - during.force_active > 0.15 * step_nm * expected
    assert np.all(np.diff(after) > 0)
    assert after[-1] > 0.95 * before.force_active
    if step_nm == 5.0:
        assert during.force_active < 0 < during.force


def test_fast_shortening_gives_negative_bridge_force_with_offset_not_total():
    p = preset("thesis").replace(passive_offset_N_per_m2=5e4)
    v = 2000.0  # nm/s shortening
    L_start = 1392.0 + v * 0.025
    hs = HalfSarcomere(p, initial_length_nm=L_start)
    for _ in range(1000):
        hs.step(DT, 1.0, L_start)
    out = [hs.step(DT, 1.0, L_start - v * DT * (k + 1)) for k in range(50)]
    active = np.array([o.force_active for o in out])
    total = np.array([o.force for o in out])
    assert active.min() < -1e4
    assert total.min() >= -1e-6 * F_ISO


# ------------------------------------------------------------------------ slack
def test_shortening_faster_than_bridges_follow_goes_slack():
    hs = HalfSarcomere()
    for _ in range(1500):
        hs.step(DT, 1.0, L0)
    L = L0
    outs = []
    for _ in range(100):
        L -= 5.0  # 5000 nm/s
        outs.append(hs.step(DT, 1.0, L))
    slack = [o for o in outs if o.slack]
    assert len(slack) > 50
    for o in slack:
        assert o.hs_length > o.cmd_length
        assert abs(o.force) <= 1e-6 * F_ISO
    assert all(o.hs_length >= 815.0 for o in outs)
    assert min(o.cmd_length for o in outs) < 815.0


def test_length_never_below_minimum_and_recovers_to_command():
    hs = HalfSarcomere()
    for _ in range(500):
        hs.step(DT, 1.0, L0)
    r = hs.step(DT, 1.0, 300.0)  # command far below the 815 nm minimum
    assert r.slack and r.hs_length >= 815.0
    lengths = []
    for _ in range(1500):
        r = hs.step(DT, 1.0, 1140.0)
        lengths.append(r.hs_length)
    # the active bridges pull the slack half-sarcomere back onto the command
    assert np.all(np.diff(lengths) <= 0)
    assert not r.slack and r.hs_length == 1140.0


def test_relaxed_muscle_without_passive_force_follows_shortening_commands():
    # MODEL_SPEC "Slack", nothing bound: with no bound bridges and no passive force
    # the half-sarcomere bears no force at any length: unloaded, it follows the command
    hs = HalfSarcomere()
    r = hs.step(DT, 0.0, 1100.0)
    assert not r.slack and r.hs_length == 1100.0 and r.force == 0.0
    # the model before that rule (slack rules off): L_zero is the current length, so any
    # shortening left the half-sarcomere slack there
    old = HalfSarcomere(preset("thesis").replace(**HalfSarcomereParams.slack_rules_off()))
    r = old.step(DT, 0.0, 1100.0)
    assert r.slack and r.hs_length == L0 and r.force == 0.0
    # with the linear passive force on it shortens to its slack length instead
    hp = HalfSarcomere("thesis_passive")
    r = hp.step(DT, 0.0, 1000.0)
    assert r.slack and r.hs_length == pytest.approx(1050.0, abs=1e-6)
    assert r.force == pytest.approx(0.0, abs=1e-6)
    r = hp.step(DT, 0.0, 1100.0)
    assert not r.slack and r.force == pytest.approx(100.0 * 50.0)


def test_stretch_raises_force_and_release_makes_slack_then_recovers():
    hs = HalfSarcomere()
    for _ in range(1000):
        iso = hs.step(DT, 1.0, L0)
    L = L0
    for _ in range(100):
        L += 0.5
        stretched = hs.step(DT, 1.0, L)
    assert stretched.force > iso.force
    released = hs.step(DT, 1.0, L - 20.0)
    assert released.slack


# ---------------------------------------------------------------------- history
def history_protocol(rest_s: float, hold_s: float = 2.0):
    v = 118.2
    ramp = v * DT * np.arange(1, 601)
    cycle = np.concatenate([1130.0 + ramp, 1130.0 + v * 0.6 - ramp])
    parts = [np.full(int(round(hold_s / DT)), 1130.0), cycle, cycle,
             np.full(int(round(rest_s / DT)), 1130.0), cycle]
    starts = [parts[0].size, parts[0].size + 1200, parts[0].size + 2400 + parts[3].size]
    return np.concatenate(parts), starts


def srs_peak(force: np.ndarray, start: int) -> float:
    """Height of the early-stretch force peak above the force 300 ms into the stretch."""
    seg = force[start:start + 301]
    return float(seg.max() - seg[-1])


def test_history_protocol_short_range_stiffness_and_thixotropy():
    rests = [0.0, 3.5, 4.0, 10.0]
    peaks_third = []
    for rest in rests:
        L, starts = history_protocol(rest)
        r = simulate("thesis", DT, np.ones_like(L), L)
        first, second, third = (srs_peak(r["force"], s) for s in starts)
        assert first > 0.015 * F_ISO  # a clear short-range-stiffness peak
        assert second < 0.1 * first  # none right after a movement
        peaks_third.append(third)
    assert peaks_third[0] < 0.1 * first
    assert np.all(np.diff(peaks_third) > 0)  # regained monotonically with rest
    assert peaks_third[-1] == pytest.approx(first, rel=0.02)


# --------------------------------------------------------------- API and state
def test_state_round_trip_is_bit_identical():
    hs = HalfSarcomere()
    for k in range(400):
        hs.step(DT, 1.0 if k > 20 else 0.0, L0 + 30 * math.sin(k / 15))
    state = hs.get_state()

    def run():
        rng = np.random.default_rng(3)
        return [hs.step(DT, rng.uniform(), L0 + rng.normal(0, 20)) for _ in range(200)]

    a = run()
    hs.set_state(state)
    b = run()
    assert a == b
    assert any(r.slack for r in a)  # the continuation exercises slack steps too


def test_reset_returns_to_rest_and_repeats_exactly():
    hs = HalfSarcomere(initial_length_nm=1200.0)
    first = [hs.step(DT, 1.0, 1200.0 - k * 0.3) for k in range(300)]
    hs.reset()
    assert hs.hs_length_nm == 1200.0 and hs.time_s == 0.0
    assert not hs.bound_distribution.any()
    again = [hs.step(DT, 1.0, 1200.0 - k * 0.3) for k in range(300)]
    assert first == again


def test_distribution_and_grid_are_readable():
    hs = HalfSarcomere()
    assert hs.x_nm.shape == (81,) and hs.x_nm[0] == -20.0 and hs.x_nm[-1] == 20.0
    for _ in range(500):
        r = hs.step(DT, 1.0, L0)
    n = hs.bound_distribution
    assert n.shape == (81,) and n.sum() == pytest.approx(r.f_bound)
    n[:] = 0  # a copy: the model is untouched
    assert hs.bound_distribution.sum() == pytest.approx(r.f_bound)


def test_batch_with_different_parameters_matches_single_cells():
    ps = [preset("thesis"), preset("thesis_passive"), preset("gaussian_quartic"),
          preset("thesis").replace(passive_offset_N_per_m2=3e4)]
    b = HalfSarcomereBatch(ps, initial_length_nm=L0)
    singles = [HalfSarcomere(p) for p in ps]
    rng = np.random.default_rng(11)
    for _ in range(300):
        fa = rng.uniform(0, 1, size=4)
        L = L0 + rng.normal(0, 5, size=4)
        rb = b.step(DT, fa, L)
        for i, s in enumerate(singles):
            rs = s.step(DT, fa[i], L[i])
            assert rb.force[i] == pytest.approx(rs.force, rel=1e-12, abs=1e-9)
            assert rb.hs_length[i] == pytest.approx(rs.hs_length, rel=1e-13)
            assert bool(rb.slack[i]) == rs.slack


def test_rate_sets_are_configurable_and_capped():
    hq = HalfSarcomere("gaussian_quartic")
    ht = HalfSarcomere("thesis")
    fq, gq = hq.rates_per_s()
    ft, gt = ht.rates_per_s()
    assert not np.allclose(gq, gt)
    x = hq.x_nm
    p = hq.params
    expected_g = np.minimum(p.k2_per_s + p.k3_per_s_nm4 * (x + p.x_ps_nm) ** 4, 5000.0)
    np.testing.assert_allclose(gq, expected_g)
    # thesis detachment pieces at sample strains (MODEL_SPEC)
    i = {float(v): k for k, v in enumerate(x)}
    assert gt[i[-4.0]] == 3.0
    assert gt[i[0.0]] == pytest.approx(3.3 + 0.1 * 27)
    assert gt[i[-10.0]] == pytest.approx(3.3 + abs(0.2 * (-4.0) ** 3))
    capped = HalfSarcomere(preset("thesis").replace(max_rate_per_s=50.0))
    assert capped.rates_per_s()[1].max() == 50.0
    for _ in range(2000):
        r = hq.step(DT, 1.0, L0)
    assert r.force > 0 and math.isfinite(r.force)


def test_passive_force_options():
    p = preset("thesis_passive")
    hs = HalfSarcomere(p, initial_length_nm=1200.0)
    r = hs.step(DT, 0.0, 1200.0)
    assert r.force_passive == pytest.approx(100.0 * 150.0)
    pe = preset("thesis").replace(passive_mode="exponential", passive_sigma_N_per_m2=200.0,
                                  passive_length_scale_nm=40.0)
    r = HalfSarcomere(pe, initial_length_nm=1130.0).step(DT, 0.0, 1130.0)
    assert r.force_passive == pytest.approx(200.0 * math.expm1(80.0 / 40.0))


# ------------------------------------------------------------------- bad input
@pytest.mark.parametrize("f_act", [float("nan"), float("inf"), -0.1, 1.5])
def test_bad_activation_is_rejected_by_name(f_act):
    hs = HalfSarcomere()
    before = hs.get_state()
    with pytest.raises(ModelInputError, match="f_act"):
        hs.step(DT, f_act, L0)
    after = hs.get_state()
    assert np.array_equal(before["n"], after["n"]) and after["step_count"] == 0


@pytest.mark.parametrize("length", [float("nan"), float("inf"), -5.0, 0.0])
def test_bad_length_is_rejected_by_name(length):
    with pytest.raises(ModelInputError, match="cmd_length_nm"):
        HalfSarcomere().step(DT, 1.0, length)


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan"), float("inf"), "x"])
def test_bad_dt_is_rejected_by_name(dt):
    with pytest.raises(ModelInputError, match="dt_s"):
        HalfSarcomere().step(dt, 1.0, L0)


def test_too_long_dt_is_rejected_with_reason():
    with pytest.raises(ModelInputError, match="dt=0.05"):
        HalfSarcomere().step(0.05, 1.0, L0)


@pytest.mark.parametrize("changes,name", [
    ({"dx_nm": -0.5}, "dx_nm"), ({"dx_nm": 0.3}, "dx_nm"), ({"k_cb_N_per_m": 0.0}, "k_cb"),
    ({"rate_set": "nope"}, "rate_set"), ({"passive_mode": "cubic"}, "passive_mode"),
    ({"x_ps_nm": float("nan")}, "x_ps_nm"), ({"min_length_nm": -1.0}, "min_length_nm"),
    ({"head_density_per_m2": "many"}, "head_density_per_m2"),
])
def test_invalid_parameter_sets_name_the_parameter(changes, name):
    with pytest.raises(ParameterError, match=name):
        preset("thesis").replace(**changes)


def test_parameters_load_from_yaml_and_json(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("preset: thesis_passive\nk_passive_N_per_m2_per_nm: 50\nx_ps_nm: 3\n")
    p = HalfSarcomereParams.from_yaml(f)
    assert p.passive_mode == "linear" and p.k_passive_N_per_m2_per_nm == 50.0
    assert p.x_ps_nm == 3.0
    assert HalfSarcomereParams.from_json(p.to_json()) == p
    out = tmp_path / "out.yaml"
    p.to_yaml(out)
    assert HalfSarcomereParams.from_yaml(out) == p
    bad = tmp_path / "bad.yaml"
    bad.write_text("no_such_parameter: 3\n")
    with pytest.raises(ParameterError, match="no_such_parameter"):
        HalfSarcomereParams.from_yaml(bad)
    with pytest.raises(ParameterError, match="unknown preset"):
        preset("nope")


# ------------------------------------------------------------------ passive force
@pytest.mark.parametrize("mode", ["linear", "exponential"])
def test_passive_force_never_pushes_below_its_slack_length(mode):
    """The thesis: passive force exists only at or above its slack length. A spring that
    pushed below it would make every short, active half-sarcomere fall slack."""
    p = preset("thesis_passive").replace(passive_mode=mode)
    lengths = np.array([850.0, 950.0, 1000.0, 1050.0, 1100.0, 1300.0])  # >= min 815 nm
    b = HalfSarcomereBatch([p] * lengths.size, lengths.size, initial_length_nm=lengths)
    np.testing.assert_array_equal(b.passive_force(lengths)[:4], 0.0)
    assert np.all(b.passive_force(lengths)[4:] > 0)
    for _ in range(1500):
        r = b.step(DT, np.ones(lengths.size), lengths)
    assert not np.any(r.slack)
    np.testing.assert_array_equal(r.hs_length, lengths)
    np.testing.assert_array_equal(r.force_passive[:4], 0.0)
    # below the slack length the force is the bridges' alone, as without passive force
    bare = HalfSarcomereBatch([preset("thesis")] * 4, 4, initial_length_nm=lengths[:4])
    for _ in range(1500):
        rb = bare.step(DT, np.ones(4), lengths[:4])
    np.testing.assert_allclose(r.force[:4], rb.force, rtol=1e-12, atol=1e-9)
