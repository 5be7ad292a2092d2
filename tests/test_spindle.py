"""The two-fiber cross-bridge spindle: signature results, thresholds, invariants, state."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from xbridge_ros.core.model import ModelInputError
from xbridge_ros.core.params import ParameterError, preset
from xbridge_ros.core.spindle import (
    Spindle,
    SpindleBatch,
    SpindleParams,
    default_bag_params,
    slowed_cycling,
)
from xbridge_ros.experiments.spindle import run_spindle_experiment


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    """The quick spindle experiment, run once: (summary returned, JSON re-read, out dir)."""
    out = tmp_path_factory.mktemp("spindle")
    summary = run_spindle_experiment(out, quick=True)
    return summary, json.loads((out / "spindle_summary.json").read_text()), out


@pytest.fixture(scope="module")
def history(experiment):
    return experiment[1]["history"]


@pytest.fixture(scope="module")
def velocity(experiment):
    return experiment[1]["velocity"]


@pytest.fixture(scope="module")
def resting_ia() -> float:
    sp = Spindle(initial_length_nm=1130.0)
    return sp.settle(3.0).ia_rate_spikes_per_s


# ------------------------------------------------------------ signature results
def test_initial_burst_after_rest(history, resting_ia):
    b = np.array(history["burst_spikes_per_s"])
    late_first = history["late_ramp_ia_spikes_per_s"][0][0]
    first = b[0, 0]
    # the experiment's rested spindle is the one settled here
    assert history["resting_ia_spikes_per_s"] == pytest.approx(resting_ia, rel=1e-12)
    # a burst: well above the resting rate and above the later ramp response ...
    assert resting_ia > 0
    assert first > 3 * resting_ia
    assert first > 1.5 * late_first
    # ... at the onset: the ramp's maximum comes within the burst window
    assert history["ramp_peak_time_s"][0][0] <= 0.05
    # the same for every variant (the first stretch does not depend on the rest)
    np.testing.assert_allclose(b[:, 0], first, rtol=1e-9)


def test_burst_reduced_on_repeated_stretch(history):
    b = np.array(history["burst_spikes_per_s"])
    assert history["burst_second_spikes_per_s"] == b[0, 1] < 0.5 * b[0, 0]
    # the third stretch straight after the second is reduced as well
    assert history["rest_s"][0] == 0.0
    assert b[0, 2] < 0.5 * b[0, 0]
    # the repeated stretch's response comes late (the bag fibre takes up slack first)
    t_peak = np.array(history["ramp_peak_time_s"])
    assert t_peak[0, 1] > 5 * t_peak[0, 0]


def test_burst_recovers_monotonically_with_rest(history):
    rests = history["rest_s"]
    third = np.array(history["burst_third_spikes_per_s"])
    first = history["burst_first_spikes_per_s"]
    assert rests == sorted(rests)
    assert np.all(np.diff(third) >= -1e-6 * first), third
    assert history["third_recovers_monotonically"] is True
    assert third[-1] >= 0.95 * first                 # 10 s of rest: recovered
    assert third[-1] > third[0] + 0.5 * first        # and the recovery is large
    # the delay of the third stretch's peak shrinks with rest, back to the first's
    t3 = np.array(history["ramp_peak_time_s"])[:, 2]
    assert np.all(np.diff(t3) <= 1e-9), t3
    assert t3[-1] == pytest.approx(history["ramp_peak_time_s"][0][0])
    # recovery needs the bag fibre taut again: not before its slack has ended
    r90 = history["rest_s_to_90_percent"]
    assert r90 is not None and r90 >= history["bag_slack_after_second_release_s"] - 1.0


def test_dynamic_firing_rises_with_velocity(velocity):
    dyn = np.array(velocity["dynamic_ia_spikes_per_s"])
    peak = np.array(velocity["peak_ia_spikes_per_s"])
    assert np.all(np.diff(dyn) > 0), dyn
    assert np.all(np.diff(peak) >= 0), peak
    assert dyn[-1] > 1.3 * dyn[0]
    assert np.all(np.diff(velocity["dynamic_index_ia_spikes_per_s"]) > 0)
    assert np.all(np.diff(velocity["dynamic_ii_spikes_per_s"]) > 0)
    # the static response after the ramp does not carry the velocity
    static = np.array(velocity["static_ia_spikes_per_s"])
    assert np.all(static < dyn)
    assert np.ptp(static) < 0.2 * np.ptp(dyn)


def test_fusimotor_protocol(experiment):
    fus = experiment[1]["fusimotor"]
    k = {name: i for i, name in enumerate(fus["conditions"])}
    none, gd, gs = k["none"], k["gamma_dynamic"], k["gamma_static"]
    peak, di = fus["peak_ia_spikes_per_s"], fus["dynamic_index_ia_spikes_per_s"]
    # gamma dynamic: a larger burst and dynamic index; II (chain fibre only) unchanged
    assert peak[gd] > 1.5 * peak[none] and di[gd] > 1.5 * di[none]
    assert fus["static_ii_spikes_per_s"][gd] == pytest.approx(
        fus["static_ii_spikes_per_s"][none])
    # gamma static: higher held Ia and II; the burst grows far less than with gamma dynamic
    assert fus["static_ia_spikes_per_s"][gs] > 2 * fus["static_ia_spikes_per_s"][none]
    assert fus["static_ii_spikes_per_s"][gs] > 2 * fus["static_ii_spikes_per_s"][none]
    assert peak[gs] - peak[none] < 0.25 * (peak[gd] - peak[none])


def test_experiment_writes_outputs(experiment):
    summary, data, out = experiment
    assert data["history"]["burst_first_spikes_per_s"] == summary["history"][
        "burst_first_spikes_per_s"]
    assert data["all_finite_nonnegative"] is True
    assert data["params"] == SpindleParams().to_dict()
    for name in ("spindle_history.csv", "spindle_velocity.csv"):
        lines = (out / name).read_text().splitlines()
        assert len(lines) > 100 and "ia_spikes_per_s" in lines[0]
    assert len((out / "spindle_measures.csv").read_text().splitlines()) == 1 + 5 * 3 + 3
    png = (out / "spindle.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000


# -------------------------------------------------------------- fusimotor drive
def test_gamma_dynamic_raises_dynamic_response_gamma_static_the_static():
    L = np.concatenate([np.linspace(1130.0, 1190.0, 500), np.full(500, 1190.0)])
    runs = {}
    for gd, gs in ((0.0, 0.0), (0.5, 0.0), (0.0, 0.5)):
        sp = Spindle(initial_length_nm=1130.0)
        sp.settle(2.0, gamma_dynamic=gd, gamma_static=gs)
        runs[gd, gs] = [sp.step(1e-3, x, gd, gs) for x in L]
    dyn = {k: np.mean([o.dynamic_drive for o in v[400:500]]) for k, v in runs.items()}
    stat = {k: np.mean([o.static_drive for o in v[900:]]) for k, v in runs.items()}
    ii = {k: np.mean([o.ii_rate_spikes_per_s for o in v[900:]]) for k, v in runs.items()}
    assert dyn[0.5, 0.0] > 1.5 * dyn[0.0, 0.0]
    assert stat[0.0, 0.5] > 1.5 * stat[0.0, 0.0]
    assert stat[0.5, 0.0] == pytest.approx(stat[0.0, 0.0])   # gamma dynamic: bag only
    assert ii[0.0, 0.5] > ii[0.0, 0.0] == pytest.approx(ii[0.5, 0.0])


# ------------------------------------------------------------------- threshold
def _trace(params: SpindleParams, n: int = 700):
    sp = Spindle(params, initial_length_nm=1130.0)
    sp.settle(1.0)
    L = np.concatenate([np.linspace(1130.0, 1190.0, n // 2), np.linspace(1190.0, 1130.0,
                                                                          n - n // 2)])
    return [sp.step(1e-3, x, 0.2, 0.2) for x in L]


def test_rate_threshold_subtracts_and_rectifies():
    base = SpindleParams()
    delta = 40.0
    a = _trace(base)
    b = _trace(base.replace(ia_threshold_spikes_per_s=base.ia_threshold_spikes_per_s + delta,
                            ii_threshold_spikes_per_s=base.ii_threshold_spikes_per_s + delta))
    ia_a = np.array([o.ia_rate_spikes_per_s for o in a])
    ia_b = np.array([o.ia_rate_spikes_per_s for o in b])
    ii_a = np.array([o.ii_rate_spikes_per_s for o in a])
    ii_b = np.array([o.ii_rate_spikes_per_s for o in b])
    np.testing.assert_allclose(ia_b, np.maximum(0.0, ia_a - delta), atol=1e-9)
    np.testing.assert_allclose(ii_b, np.maximum(0.0, ii_a - delta), atol=1e-9)
    assert np.any(ia_b == 0.0) and np.any(ia_b > 0.0)   # both sides of the threshold


def test_force_thresholds_silence_the_endings():
    p = SpindleParams(dynamic_threshold_bag_N_per_m2=1e7, static_threshold_chain_N_per_m2=1e7,
                      k_yank_bag_spikes_per_s_per_N_per_m2_per_s=0.0,
                      ia_threshold_spikes_per_s=0.0, ii_threshold_spikes_per_s=0.0)
    out = _trace(p)
    assert all(o.bag_force > 0 for o in out[:200])
    assert all(o.ia_rate_spikes_per_s == 0.0 and o.ii_rate_spikes_per_s == 0.0 for o in out)
    # below threshold the yank term alone drives the ending during the stretch
    q = p.replace(k_yank_bag_spikes_per_s_per_N_per_m2_per_s=1e-4)
    assert max(o.ia_rate_spikes_per_s for o in _trace(q)) > 10.0


def test_yank_is_positive_part_of_force_rate_without_filter():
    p = SpindleParams(yank_filter_time_constant_s=0.0)
    sp = Spindle(p, initial_length_nm=1130.0)
    prev = sp.settle(1.0).bag_force
    dt = 1e-3
    for x in np.concatenate([np.linspace(1130, 1160, 100), np.linspace(1160, 1140, 50)]):
        o = sp.step(dt, float(x))
        assert o.bag_yank == pytest.approx(max(0.0, (o.bag_force - prev) / dt), rel=1e-9,
                                           abs=1e-6)
        prev = o.bag_force


def test_yank_filter_smooths_a_length_step():
    peaks = {}
    for tau in (0.0, 0.005):
        sp = Spindle(SpindleParams(yank_filter_time_constant_s=tau), initial_length_nm=1130.0)
        sp.settle(1.0)
        peaks[tau] = max(sp.step(1e-3, 1135.0).bag_yank for _ in range(20))
    assert 0 < peaks[0.005] < 0.5 * peaks[0.0]


# ------------------------------------------------------- invariants (property based)
segment = st.tuples(
    st.floats(-3000.0, 3000.0),     # velocity, nm/s
    st.floats(0.0, 1.0),            # gamma dynamic
    st.floats(0.0, 1.0),            # gamma static
    st.integers(1, 40),             # steps
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(protocol=st.lists(segment, min_size=1, max_size=6),
       dt=st.sampled_from([2e-4, 1e-3, 2e-3]))
def test_rates_finite_nonnegative_under_random_protocols(protocol, dt):
    sp = SpindleBatch(SpindleParams(), 2, initial_length_nm=[1130.0, 1160.0])
    L = np.array([1130.0, 1160.0])
    rmax = SpindleParams().max_rate_spikes_per_s
    for v, gd, gs, steps in protocol:
        for _ in range(steps):
            L = np.clip(L + np.array([v, -v]) * dt, 700.0, 2000.0)
            o = sp.step(dt, L, gd, [gs, 1.0 - gs])
            for rate in (o.ia_rate_spikes_per_s, o.ii_rate_spikes_per_s):
                assert np.all(np.isfinite(rate)) and np.all(rate >= 0.0)
                assert np.all(rate <= rmax)
            assert np.all(np.isfinite(o.bag_yank)) and np.all(o.bag_yank >= 0.0)
            assert np.all(np.isfinite(o.bag_force)) and np.all(np.isfinite(o.chain_force))


# ------------------------------------------------------------------------ state
def test_state_round_trip_bit_identical():
    sp = Spindle(initial_length_nm=1130.0)
    sp.settle(0.5)
    for x in np.linspace(1130, 1170, 200):
        sp.step(1e-3, float(x), 0.3, 0.1)
    state = sp.get_state()
    L = np.concatenate([np.linspace(1170, 1100, 300), np.full(100, 1100.0)])
    a = [sp.step(1e-3, float(x), 0.4, 0.2) for x in L]
    other = Spindle(initial_length_nm=1300.0)
    other.set_state(state)
    b = [other.step(1e-3, float(x), 0.4, 0.2) for x in L]
    assert a == b
    # get_state returns copies: stepping on did not change the saved state
    again = Spindle()
    again.set_state(state)
    assert again.step(1e-3, 1170.0, 0.4, 0.2) == a[0]


def test_reset_returns_to_rest():
    sp = Spindle(initial_length_nm=1130.0)
    first = [sp.step(1e-3, 1130.0 + i * 0.05) for i in range(300)]
    sp.reset()
    assert sp.time_s == 0.0 and sp.last.bag_yank == 0.0
    assert [sp.step(1e-3, 1130.0 + i * 0.05) for i in range(300)] == first


def test_batch_matches_single_spindles():
    lengths = np.stack([np.linspace(1130, 1180, 200), np.linspace(1160, 1120, 200)], axis=1)
    batch = SpindleBatch(SpindleParams(), 2, initial_length_nm=[1130.0, 1160.0])
    singles = [Spindle(initial_length_nm=1130.0), Spindle(initial_length_nm=1160.0)]
    for row in lengths:
        ob = batch.step(1e-3, row, [0.1, 0.6], [0.5, 0.0])
        for j, (gd, gs) in enumerate(((0.1, 0.5), (0.6, 0.0))):
            os_ = singles[j].step(1e-3, float(row[j]), gd, gs)
            assert ob.spindle(j).ia_rate_spikes_per_s == pytest.approx(
                os_.ia_rate_spikes_per_s, rel=1e-12, abs=1e-12)
            assert ob.spindle(j).bag_force == pytest.approx(os_.bag_force, rel=1e-12)


# ---------------------------------------------------------------- inputs, params
def test_invalid_input_raises_and_leaves_state():
    sp = Spindle(initial_length_nm=1130.0)
    sp.settle(0.2)
    before = sp.get_state()
    for args in ((1e-3, 1130.0, 1.5, 0.0), (1e-3, 1130.0, 0.0, -0.1),
                 (1e-3, float("nan"), 0.0, 0.0), (0.0, 1130.0, 0.0, 0.0),
                 (1e-3, 1130.0, float("nan"), 0.0)):
        with pytest.raises(ModelInputError):
            sp.step(*args)
    after = sp.get_state()
    assert after["fibers"]["time_s"] == before["fibers"]["time_s"]
    np.testing.assert_array_equal(after["fibers"]["n"], before["fibers"]["n"])
    np.testing.assert_array_equal(after["yank_filtered"], before["yank_filtered"])


def test_params_validation_and_presets():
    with pytest.raises(ParameterError):
        SpindleParams(baseline_activation_bag=1.5)
    with pytest.raises(ParameterError):
        SpindleParams(k_yank_bag_spikes_per_s_per_N_per_m2_per_s=-1.0)
    with pytest.raises(ParameterError):
        SpindleParams().replace(no_such_gain=1.0)
    with pytest.raises(ParameterError):
        SpindleParams(chain_params=preset("thesis").replace(dx_nm=1.0))
    bag, thesis = default_bag_params(), preset("thesis_passive")
    assert bag.attach_rate_per_s < thesis.attach_rate_per_s
    assert bag.detach_base_per_s < thesis.detach_base_per_s
    assert slowed_cycling(thesis, 1.0) == thesis
    p = SpindleParams(length_gain=0.8)
    assert SpindleParams.from_dict(json.loads(json.dumps(p.to_dict()))) == p


def test_length_mapping_scales_stretch():
    p = SpindleParams(length_gain=0.5, length_reference_nm=1130.0)
    sp = Spindle(p, initial_length_nm=1130.0)
    o = sp.step(1e-3, 1140.0)
    assert o.bag_length == pytest.approx(1135.0) and o.chain_length == pytest.approx(1135.0)
