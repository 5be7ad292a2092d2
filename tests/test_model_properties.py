"""Invariants of the model under random protocols (property-based)."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from xbridge_ros.core import HalfSarcomereBatch, preset
from xbridge_ros.core.model import numba_available

PRESETS = ["thesis", "thesis_passive", "gaussian_quartic", "offset"]


def make(name: str, n_cells: int = 1) -> HalfSarcomereBatch:
    p = preset("thesis").replace(passive_offset_N_per_m2=2e4) if name == "offset" \
        else preset(name)
    return HalfSarcomereBatch(p, n_cells, initial_length_nm=1160.0)


segment = st.tuples(
    st.floats(0.0, 1.0),                      # activation
    st.floats(-6000.0, 6000.0),               # velocity, nm/s (negative = shortening)
    st.integers(1, 40),                       # steps
)
protocols = st.lists(segment, min_size=1, max_size=8)


def run_protocol(model: HalfSarcomereBatch, protocol, dt: float = 1e-3):
    """Yield (previous state, result) for every step of a piecewise protocol."""
    L = 1160.0
    for f_act, v, steps in protocol:
        for _ in range(steps):
            L = float(np.clip(L + v * dt, 500.0, 2100.0))
            prev_fb = model.bound_distribution.sum(axis=1)
            prev_L = model.hs_length_nm
            yield prev_fb, prev_L, model.step(dt, f_act, L)


def max_overlap_between(model: HalfSarcomereBatch, a: float, b: float) -> float:
    lo, hi = min(a, b), max(a, b)
    p = model.params[0]
    if lo <= p.thin_filament_nm + p.bare_zone_nm and hi >= p.thin_filament_nm:
        return 1.0
    return float(max(model.overlap(lo)[0], model.overlap(hi)[0]))


settings_ = settings(max_examples=25, deadline=None,
                     suppress_health_check=[HealthCheck.too_slow])


@settings_
@given(protocol=protocols, which=st.sampled_from(PRESETS))
def test_populations_stay_physical(protocol, which):
    model = make(which)
    for prev_fb, prev_L, r in run_protocol(model, protocol):
        n = model.bound_distribution
        assert np.all(n >= 0.0)
        assert np.all(np.isfinite(n))
        assert np.isfinite(r.force).all() and np.isfinite(r.hs_length).all()
        # attachment only fills sites that activation and overlap make available; the
        # slack form attaches at an intermediate length L1 (the zero-force length), which
        # always lies between the previous and the final length (the final one lies
        # between L1 and the command), so the overlap bound over that span covers it
        cap = r.f_act[0] * max_overlap_between(model, prev_L[0], r.hs_length[0])
        assert r.f_bound[0] <= max(prev_fb[0], cap) + 1e-12
        assert r.hs_length[0] >= model.params[0].min_length_nm
        if r.slack[0]:
            assert r.hs_length[0] != r.cmd_length[0]
        else:
            assert r.hs_length[0] == r.cmd_length[0]


@settings_
@given(protocol=protocols, split=st.integers(0, 100), which=st.sampled_from(PRESETS))
def test_state_round_trip_and_determinism(protocol, split, which):
    a = make(which)
    steps = list(run_protocol(a, protocol))
    outs_a = [(r.force.copy(), r.hs_length.copy(), r.f_bound.copy()) for *_, r in steps]
    # same inputs, a fresh model: bit-identical
    b = make(which)
    outs_b = [(r.force.copy(), r.hs_length.copy(), r.f_bound.copy())
              for *_, r in run_protocol(b, protocol)]
    for x, y in zip(outs_a, outs_b):
        assert all(np.array_equal(u, v) for u, v in zip(x, y))
    # save part-way, run on, restore, run on again: bit-identical
    c = make(which)
    gen = run_protocol(c, protocol)
    k = min(split, len(outs_a))
    for _ in range(k):
        next(gen)
    state = c.get_state()
    rest1 = [(r.force.copy(), r.hs_length.copy()) for *_, r in gen]
    c.set_state(state)
    L = 1160.0
    inputs = []
    for f_act, v, n_steps in protocol:
        for _ in range(n_steps):
            L = float(np.clip(L + v * 1e-3, 500.0, 2100.0))
            inputs.append((f_act, L))
    rest2 = []
    for f_act, L in inputs[k:]:
        r = c.step(1e-3, f_act, L)
        rest2.append((r.force.copy(), r.hs_length.copy()))
    assert len(rest1) == len(rest2)
    for x, y in zip(rest1, rest2):
        assert np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1])


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_batch_cells_are_independent(seed):
    rng = np.random.default_rng(seed)
    batch = make("thesis", 3)
    singles = [make("thesis") for _ in range(3)]
    L = np.full(3, 1160.0)
    for _ in range(120):
        fa = rng.uniform(0, 1, 3)
        L = np.clip(L + rng.normal(0, 4, 3), 700, 1800)
        rb = batch.step(1e-3, fa, L)
        for i, s in enumerate(singles):
            rs = s.step(1e-3, fa[i], L[i])
            assert abs(rb.force[i] - rs.force[0]) <= 1e-9 * max(1.0, abs(rs.force[0]))
            assert rb.slack[i] == rs.slack[0]


BACKENDS = ["numpy", "numba"] if numba_available() else ["numpy"]
# held commands anywhere from below the minimum length to beyond filament overlap
jumps = st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(600.0, 2100.0),
                           st.integers(1, 30)), min_size=1, max_size=6)


@settings_
@given(protocol=jumps, which=st.sampled_from(PRESETS), backend=st.sampled_from(BACKENDS))
def test_unloaded_and_zero_force_steps_follow_the_command(protocol, which, backend):
    # MODEL_SPEC "Slack": a step that starts with (almost) nothing bound and no passive
    # force up to max(L, target), or with |F| within the force tolerance and a command
    # not shorter than L, is ordinary length control: L goes to the target exactly
    p = preset("thesis").replace(passive_offset_N_per_m2=2e4) if which == "offset" \
        else preset(which)
    model = HalfSarcomereBatch(p, 1, initial_length_nm=1160.0, backend=backend)
    for f_act, cmd, steps in protocol:
        target = max(cmd, p.min_length_nm)
        for _ in range(steps):
            fb0, F0 = float(model.last.f_bound[0]), float(model.last.force[0])
            L_prev = float(model.hs_length_nm[0])
            r = model.step(1e-3, f_act, cmd)
            unloaded = fb0 < p.slack_min_bound_fraction and \
                float(model.passive_force(max(L_prev, target))[0]) == 0.0
            zero = abs(F0) <= p.force_tolerance_N_per_m2 and target >= L_prev
            if unloaded or zero:
                assert r.hs_length[0] == target
                assert r.slack[0] == (target != cmd)
