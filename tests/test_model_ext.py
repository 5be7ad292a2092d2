"""The extensions of docs/model.md: myosin OFF state, active titin, the detachment cliff.

Off by default and the same algorithm as the two-state step when their terms vanish;
exact per-step updates; heads conserved; both backends agree; one-line parameter errors;
recorded params without the new keys replay as before.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from xbridge_ros.core import HalfSarcomereBatch, preset
from xbridge_ros.core.model import HalfSarcomere, numba_available
from xbridge_ros.core.params import HalfSarcomereParams, ParameterError
from xbridge_ros.core.rates import rates_per_s, strain_grid_nm

BACKENDS = ["numpy"] + (["numba"] if numba_available() else [])
NEW_KEYS = ("detach_cliff_x_nm", "detach_cliff_per_s", "off_state", "k_to_off_per_s",
            "k_to_on_per_s", "off_k_force", "off_force_ref_N_per_m2", "off_park_fraction",
            "off_park_x_nm", "off_park_short_fraction", "off_park_short_x_nm",
            "initial_off_fraction", "titin_k_active_N_per_m2_per_nm",
            "titin_tau_passive_s", "titin_tau_active_s")
#: the prototype OFF set of MODEL_SPEC "Beyond two states" and a titin element
PROTO = dict(off_state=True, k_to_off_per_s=0.024, k_to_on_per_s=0.62, off_k_force=0.38,
             off_park_fraction=0.76, off_park_x_nm=1.0)
TITIN = dict(titin_k_active_N_per_m2_per_nm=200.0, titin_tau_active_s=5.0)


def ext_params(base: str = "thesis", **extra) -> HalfSarcomereParams:
    return preset(base).replace(**{**PROTO, **TITIN, **extra})


def stretch_release(T: int, dt: float, v_up: float = 2000.0, v_down: float = 20000.0):
    """A stretch, a hold and a fast release (slack for the thesis rates), nm."""
    t = np.arange(T) * dt
    third = T * dt / 3
    up = np.minimum(t, third) * v_up
    down = np.clip(t - 2 * third, 0.0, None) * v_down
    return 1160.0 + up - np.minimum(down, up[-1] + 150.0)


# ----------------------------------------------------------------- defaults
def test_every_extension_is_off_by_default():
    for name in ("thesis", "thesis_passive", "gaussian_quartic", "skeletal_fast_2state"):
        p = preset(name)
        assert p.off_state is False and not p.titin_on and p.rate_set != "thesis_cliff"
        b = HalfSarcomereBatch(p)
        assert "f_off" not in b.get_state() and "titin_anchor_nm" not in b.get_state()
        assert np.all(b.off_fraction == 0.0)


def test_recorded_params_without_the_new_keys_are_the_same_set():
    for name in ("thesis", "skeletal_fast_2state"):
        old = {k: v for k, v in preset(name).to_dict().items() if k not in NEW_KEYS}
        assert HalfSarcomereParams.from_dict(old) == preset(name)


@pytest.mark.parametrize("backend", BACKENDS)
def test_vanishing_extension_terms_give_the_two_state_step_bit_for_bit(backend):
    """The extension code path with every new term zero is the two-state algorithm: the
    same outputs to the last bit (stretch, hold, slack release)."""
    dt, T = 1e-3, 600
    cmd = stretch_release(T, dt)
    fa = np.clip(np.arange(T) / 50.0, 0.0, 1.0)
    plain = HalfSarcomereBatch("thesis", 2, backend=backend)
    zero = HalfSarcomereBatch(preset("thesis").replace(off_state=True), 2, backend=backend)
    a = plain.run(dt, fa, np.stack([cmd, cmd - 3.0], 1))
    b = zero.run(dt, fa, np.stack([cmd, cmd - 3.0], 1))
    assert a["slack"].any()
    for key in ("force", "hs_length", "f_bound"):
        assert np.array_equal(a[key], b[key]), key
    assert np.array_equal(plain.bound_distribution, zero.bound_distribution)
    assert np.all(zero.off_fraction == 0.0)


# ---------------------------------------------------------------- exactness
@pytest.mark.parametrize("backend", BACKENDS)
def test_off_relaxation_is_exact_for_any_dt(backend):
    """Nothing bound (f_act 0): f_off relaxes as f_inf + (f0 - f_inf) e^{-b t} at every dt."""
    p = preset("thesis").replace(off_state=True, k_to_off_per_s=0.3, k_to_on_per_s=1.1,
                                 initial_off_fraction=0.9, attach_rate_per_s=1.0)
    b = 0.3 + 1.1
    f_inf = 0.3 / b
    exact = f_inf + (0.9 - f_inf) * math.exp(-b * 1.0)
    for dt in (1e-3, 1e-2, 0.1):
        hs = HalfSarcomere(p, backend=backend)
        assert hs.get_state()["f_off"][0] == 0.9
        T = int(round(1.0 / dt))
        hs.run(dt, np.zeros(T), np.full(T, 1160.0))
        assert hs.get_state()["f_off"][0] == pytest.approx(exact, rel=1e-12)
        assert hs.off_fraction == hs.get_state()["f_off"][0]


@pytest.mark.parametrize("backend", BACKENDS)
def test_parking_is_exactly_the_detachment_from_the_parking_bins(backend):
    """With the OFF exchange rates 0 and attachment off after a stretch, f_off gains phi
    times the heads that detached from x >= x_park: n_i (1 - e^{-g_i t}) exactly."""
    p = preset("thesis").replace(off_state=True, off_park_fraction=0.6, off_park_x_nm=1.0)
    hs = HalfSarcomere(p, backend=backend)
    hs.run(1e-3, np.ones(400), np.full(400, 1160.0))
    hs.run(1e-3, np.ones(20), 1160.0 + 2.0 * np.arange(1, 21))  # stretch 40 nm
    n0 = hs.bound_distribution
    off0 = hs.get_state()["f_off"][0]
    hs.run(1e-3, np.zeros(300), np.full(300, 1200.0))  # isometric, nothing attaches
    _, g = rates_per_s(p)
    park = strain_grid_nm(p) >= 1.0
    expected = off0 + 0.6 * float(np.sum(n0[park] * -np.expm1(-g[park] * 0.3)))
    assert hs.get_state()["f_off"][0] == pytest.approx(expected, rel=1e-9, abs=1e-15)


@pytest.mark.parametrize("backend", BACKENDS)
def test_shortening_side_parking_is_exactly_the_detachment_below_its_threshold(backend):
    """The switch of MODEL_SPEC (off by default): heads detached from x <= its threshold
    park with its fraction; with attachment off after a release, exactly."""
    p = preset("thesis").replace(off_state=True, off_park_fraction=0.0,
                                 off_park_short_fraction=0.7, off_park_short_x_nm=-2.0)
    assert preset("thesis").off_park_short_fraction == 0.0
    hs = HalfSarcomere(p, backend=backend)
    hs.run(1e-3, np.ones(400), np.full(400, 1160.0))
    hs.run(1e-3, np.ones(500), 1160.0 - 0.01 * np.arange(1, 501))  # 5 nm at 10 nm/s
    st_ = hs.get_state()
    st_["f_off"] = np.zeros(1)  # (nothing returns from OFF here: start the ledger at 0)
    hs.set_state(st_)
    n0 = hs.bound_distribution
    off0 = 0.0
    L = hs.hs_length_nm
    assert L == 1155.0  # not slack: no shift below
    hs.run(1e-3, np.zeros(200), np.full(200, L))
    _, g = rates_per_s(p)
    short = strain_grid_nm(p) <= -2.0
    expected = off0 + 0.7 * float(np.sum(n0[short] * -np.expm1(-g[short] * 0.2)))
    assert hs.get_state()["f_off"][0] == pytest.approx(expected, rel=1e-9, abs=1e-15)


@pytest.mark.parametrize("backend", BACKENDS)
def test_titin_anchor_is_exact_and_bears_no_force_isometric(backend):
    p = preset("thesis").replace(titin_k_active_N_per_m2_per_nm=300.0, titin_tau_active_s=2.0,
                                 titin_tau_passive_s=0.05)
    results = []
    for dt in (1e-3, 2e-3):
        hs = HalfSarcomere(p, backend=backend)
        T = int(round(0.5 / dt))
        r = hs.run(dt, np.ones(T), np.full(T, 1160.0))
        assert np.all(r["force_passive"] == 0.0)  # isometric: no active titin force
        T = int(round(1.0 / dt))
        r = hs.run(dt, np.ones(T), np.full(T, 1200.0))  # a 40 nm step, then hold 1 s
        results.append((hs.get_state()["titin_anchor_nm"][0], r["force_passive"][-1]))
    anchor = 1200.0 - 40.0 * math.exp(-1.0 / 2.0)
    for L_t, Fp in results:
        assert L_t == pytest.approx(anchor, rel=1e-12)
        assert Fp == pytest.approx(300.0 * (1200.0 - anchor), rel=1e-9)


# ---------------------------------------------------------------- invariants
segment = st.tuples(st.floats(0.0, 1.0), st.floats(-20000.0, 8000.0), st.integers(1, 30))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(segment, min_size=1, max_size=6), st.floats(0.0, 1.0), st.floats(0.0, 50.0))
def test_heads_are_conserved_and_backends_agree(protocol, phi, k_on):
    p = ext_params(off_park_fraction=phi, k_to_on_per_s=k_on, k_to_off_per_s=5.0,
                   off_k_force=2.0, initial_off_fraction=0.2)
    models = [HalfSarcomereBatch(p, 1, backend=be) for be in BACKENDS]
    L = 1160.0
    for f_act, v, steps in protocol:
        for _ in range(steps):
            L = float(np.clip(L + v * 1e-3, 600.0, 2000.0))
            outs = [m.step(1e-3, f_act, L) for m in models]
            for m, out in zip(models, outs, strict=True):
                f_off = float(m.off_fraction[0])
                fb = float(out.f_bound[0])
                assert 0.0 <= f_off <= 1.0
                assert fb >= 0.0 and fb + f_off <= 1.0 + 1e-12  # ON pool 1 - fb - f_off >= 0
            if len(outs) == 2:
                a, b = outs
                scale = max(1.62e5, abs(float(a.force[0])))  # rounding of the sums
                assert abs(float(a.force[0]) - float(b.force[0])) <= 1e-9 * scale
                assert float(a.hs_length[0]) == pytest.approx(float(b.hs_length[0]), abs=1e-7)
                assert float(models[0].off_fraction[0]) == pytest.approx(
                    float(models[1].off_fraction[0]), abs=1e-12)


@pytest.mark.skipif(len(BACKENDS) < 2, reason="needs numba")
def test_backends_agree_with_every_extension_on_including_slack():
    p = ext_params("skeletal_fast_2state", rate_set="thesis_cliff", detach_cliff_x_nm=6.0,
                   detach_cliff_per_s=3000.0)
    dt, T = 1e-4, 6000
    cmd = stretch_release(T, dt, v_up=300.0, v_down=30000.0)
    out = {}
    for be in BACKENDS:
        b = HalfSarcomereBatch(p, 2, backend=be)
        r = b.run(dt, np.ones((T, 2)), np.stack([cmd, cmd + 20.0], 1))
        out[be] = (r, b.off_fraction, b.titin_anchor_nm)
    a, b = out["numpy"], out["numba"]
    assert a[0]["slack"].any()
    assert np.max(np.abs(a[0]["force"] - b[0]["force"])) <= 1e-9 * np.max(np.abs(a[0]["force"]))
    assert np.allclose(a[1], b[1], rtol=0, atol=1e-12) and np.allclose(a[2], b[2], rtol=1e-13)
    assert np.all(a[1] > 0.01)  # the stretch parked heads OFF


@pytest.mark.parametrize("backend", BACKENDS)
def test_state_round_trip_continues_bit_identically(backend):
    p = ext_params()
    hs = HalfSarcomere(p, backend=backend)
    hs.run(1e-3, np.ones(200), np.linspace(1160.0, 1220.0, 200))
    st_ = hs.get_state()
    assert {"f_off", "titin_anchor_nm"} <= set(st_)
    a = hs.run(1e-3, np.ones(50), np.full(50, 1150.0))["force"]
    hs2 = HalfSarcomere(p, backend=backend)
    hs2.set_state(st_)
    b = hs2.run(1e-3, np.ones(50), np.full(50, 1150.0))["force"]
    assert np.array_equal(a, b)
    one = HalfSarcomere(p, backend=backend)  # step() (the fast path) as run()
    one.set_state(st_)
    c = [one.step(1e-3, 1.0, 1150.0).force for _ in range(50)]
    assert np.array_equal(a, np.array(c))


# ---------------------------------------------------------------- the cliff
def test_cliff_rate_set():
    base = preset("skeletal_fast_2state")
    p = base.replace(rate_set="thesis_cliff", detach_cliff_x_nm=5.0, detach_cliff_per_s=4000.0)
    x = strain_grid_nm(p)
    f0, g0 = rates_per_s(base)
    f1, g1 = rates_per_s(p)
    assert np.array_equal(f0, f1)
    assert np.array_equal(g1[x < 5.0], g0[x < 5.0])
    assert np.all(g1[x >= 5.0] == 4000.0)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("name, value", [
    ("k_to_off_per_s", -1.0), ("k_to_on_per_s", -0.1), ("off_k_force", -2.0),
    ("off_park_fraction", 1.5), ("off_park_fraction", -0.1), ("initial_off_fraction", 2.0),
    ("off_park_short_fraction", -0.5),
    ("titin_k_active_N_per_m2_per_nm", -5.0), ("titin_tau_active_s", 0.0),
    ("off_force_ref_N_per_m2", 0.0), ("detach_cliff_per_s", -1.0), ("off_state", 1),
])
def test_bad_extension_parameters_are_one_line_naming_them(name, value):
    with pytest.raises(ParameterError) as e:
        preset("thesis").replace(**{name: value})
    msg = str(e.value)
    assert name in msg and "\n" not in msg


def test_bad_off_fraction_in_a_state():
    hs = HalfSarcomere(ext_params())
    st_ = hs.get_state()
    st_["f_off"] = np.array([1.5])
    with pytest.raises(Exception, match="f_off"):
        hs.set_state(st_)
