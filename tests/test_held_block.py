"""Held-command blocks: MuscleDriver.run_held, Spindle(Batch).run_held and
MuscleTendonUnit.run_held give exactly (==, bit for bit) the outputs and the final state
of stepping one step at a time, on both backends."""

from __future__ import annotations

import math

import numpy as np
import pytest

from xbridge_ros.core.driver import DriverConfig, MuscleDriver
from xbridge_ros.core.model import BACKEND_ENV, ModelInputError, numba_available
from xbridge_ros.core.mtu import TendonParams
from xbridge_ros.core.params import preset
from xbridge_ros.core.spindle import Spindle, SpindleBatch

BACKENDS = ["numpy"] + (["numba"] if numba_available() else [])
DT = 1e-4
SUB = 10
N_HS = 1e5
AREA = 0.00255


@pytest.fixture(params=BACKENDS)
def backend(request, monkeypatch):
    """Every model of the test (the spindle's fibers too: they take "auto") on one backend."""
    monkeypatch.setenv(BACKEND_ENV, request.param)
    return request.param


def _equal(a, b, where="state") -> None:
    """Nested states equal exactly (arrays element for element, floats ==)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _equal(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        assert a.shape == b.shape and a.dtype == b.dtype, where
        assert np.array_equal(a, b), where
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _equal(x, y, f"{where}[{i}]")
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} != {b!r}"


def _mtu_commands(drv: MuscleDriver, k: int) -> dict[str, float]:
    """Block k: activation on and off, a stretch, then a fast release that goes slack."""
    t = k * SUB * DT
    L0 = drv.rest_mtu_length_m
    c = {"activation": 1.0 if 0.005 <= t < 0.06 else (0.3 if t < 0.09 else 0.0)}
    if "mtu_length_m" in drv.command_names:
        c["mtu_length_m"] = L0 * (1.0 + 0.03 * math.sin(2 * math.pi * 12.0 * t)
                                  - (0.08 * (t - 0.04) / 0.01 if 0.04 <= t < 0.05 else 0.0)
                                  - (0.08 if t >= 0.05 else 0.0))
    if "length_cmd_nm" in drv.command_names:
        c["length_cmd_nm"] = 1160.0 * (1.0 + 0.02 * math.sin(2 * math.pi * 9.0 * t))
    if "force_cmd" in drv.command_names:
        c["force_cmd"] = 50.0 if t < 0.05 else 5.0
    if "calcium_M" in drv.command_names:
        c = {"calcium_M": 1e-4 if t < 0.06 else 0.0,
             **{k2: v for k2, v in c.items() if k2 != "activation"}}
    if "gamma_dynamic" in drv.command_names and k % 7 == 3:
        c["gamma_dynamic"] = 0.4
        c["gamma_static"] = 0.1 * (k % 3)
    return c


CASES = {
    "mtu_rigid_spindle": dict(mode="mtu", tendon=None, spindle=True, spindle_settle_s=0.05),
    "mtu_rigid": dict(mode="mtu", tendon=None),
    "mtu_tendon_spindle": dict(mode="mtu", tendon=TendonParams.degroote2016(0.02, 410.0),
                               spindle=True),
    "length_spindle": dict(mode="length", spindle=True, n_half_sarcomeres_in_series=1.0,
                           cross_section_area_m2=1.0),
    "length": dict(mode="length", n_half_sarcomeres_in_series=1.0, cross_section_area_m2=1.0),
    # not covered by the block path: run_held falls back to a loop of step()
    "force_spindle": dict(mode="force", spindle=True, n_half_sarcomeres_in_series=1.0),
    "mtu_calcium_spindle": dict(mode="mtu", activation="calcium", spindle=True),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_run_held_equals_steps_bit_for_bit(case, backend):
    kw = dict(hs_params=preset("skeletal_fast"), n_half_sarcomeres_in_series=N_HS,
              cross_section_area_m2=AREA)
    kw.update(CASES[case])
    cfg = DriverConfig(backend=backend, **kw)
    one, block = MuscleDriver(cfg), MuscleDriver(cfg)
    assert block.held_block_covered == (cfg.activation == "direct" and cfg.mode != "force"
                                        and cfg.tendon is None)
    for k in range(120):
        cmd = _mtu_commands(one, k)
        ref = one.step(DT, cmd)
        for _ in range(SUB - 1):
            ref = one.step(DT)
        got = block.run_held(DT, SUB, cmd)
        _equal(got, ref, f"{case} block {k} outputs")
    _equal(block.get_state(), one.get_state(), f"{case} final state")
    _equal(block.last, one.last, f"{case} last")
    assert block.step_count == one.step_count == 120 * SUB
    # and a driver that ran blocks continues like one that stepped
    last = _mtu_commands(one, 0)
    for _ in range(3):
        _equal(block.step(DT, last), one.step(DT, last))


def test_hopper_like_protocol_goes_slack_and_hits_every_branch(backend):
    """The mtu protocol above does reach slack (so the block path is checked there)."""
    cfg = DriverConfig(mode="mtu", hs_params=preset("skeletal_fast"),
                       n_half_sarcomeres_in_series=N_HS, cross_section_area_m2=AREA,
                       backend=backend)
    drv = MuscleDriver(cfg)
    slack = 0
    for k in range(120):
        slack += bool(drv.run_held(DT, SUB, _mtu_commands(drv, k))["slack"])
    assert slack > 0


def test_run_held_checks_input_before_stepping(backend):
    cfg = DriverConfig(mode="mtu", hs_params=preset("skeletal_fast"), spindle=True,
                       n_half_sarcomeres_in_series=N_HS, cross_section_area_m2=AREA,
                       backend=backend)
    drv = MuscleDriver(cfg)
    drv.run_held(DT, SUB, {"activation": 1.0})
    before = drv.get_state()
    for bad in ({"activation": 1.5}, {"mtu_length_m": -1.0}, {"nope": 1.0},
                {"gamma_dynamic": math.nan}):
        with pytest.raises(ModelInputError):
            drv.run_held(DT, SUB, bad)
    for n in (0, -3):
        with pytest.raises(ModelInputError):
            drv.run_held(DT, n, {})
    with pytest.raises(ModelInputError):
        drv.run_held(-1.0, SUB, {})
    _equal(drv.get_state(), before)


def test_spindle_batch_run_held_equals_steps(backend):
    rng = np.random.default_rng(16)
    a, b = SpindleBatch(n_spindles=3), SpindleBatch(n_spindles=3)
    for block in range(40):
        L = 1160.0 + np.cumsum(rng.normal(0.0, 3.0, size=(25, 3)), axis=0)
        gd, gs = rng.uniform(0, 1, 3), rng.uniform(0, 1, 3)
        for row in L:
            ref = a.step(1e-3, row, gd, gs)
        got = b.run_held(1e-3, L, gd, gs)
        for f in ("ia_rate_spikes_per_s", "ii_rate_spikes_per_s", "bag_force", "bag_yank",
                  "chain_force", "bag_length", "bag_slack", "dynamic_drive"):
            assert np.array_equal(getattr(got, f), getattr(ref, f)), (block, f)
        assert got.time_s == ref.time_s
    _equal(b.get_state(), a.get_state())


def test_spindle_settle_is_the_loop_of_steps(backend):
    a, b = Spindle(initial_length_nm=1130.0), Spindle(initial_length_nm=1130.0)
    ref = a.last
    for _ in range(500):
        ref = a.step(1e-3, 1130.0, 0.2, 0.3)
    assert b.settle(0.5, 1e-3, gamma_dynamic=0.2, gamma_static=0.3) == ref
    _equal(b.get_state(), a.get_state())
    with pytest.raises(ModelInputError):
        b.run_held(1e-3, [[1160.0]])
    with pytest.raises(ModelInputError):
        b.run_held(1e-3, [1160.0, math.inf])


def test_hill_mtu_run_held_equals_steps(backend):
    from xbridge_ros.body.muscles import HillMTU, HopperMuscle

    hm = HopperMuscle(hs_params=preset("skeletal_fast"), cross_section_area_m2=AREA,
                      spindle_settle_s=0.05)
    one = HillMTU(hm, sigma_max_N_per_m2=1.6e5, v_max_L0_per_s=10.0)
    block = HillMTU(hm, sigma_max_N_per_m2=1.6e5, v_max_L0_per_s=10.0)
    for k in range(60):
        cmd = _mtu_commands(one, k)
        cmd["mtu_velocity_m_per_s"] = -0.1 * math.cos(k / 5.0)
        ref = one.step(DT, cmd)
        for _ in range(SUB - 1):
            ref = one.step(DT)
        _equal(block.run_held(DT, SUB, cmd), ref, f"hill block {k}")
    _equal(block.get_state(), one.get_state())


@pytest.mark.skipif(not numba_available(), reason="needs numba")
def test_a_changed_afferent_function_flushes_the_kernel_cache(monkeypatch):
    """run_spindle_cells compiles spindle.afferent_rates in; numba's cache of kernels.py
    does not see a change of spindle.py, so the kernels check a digest of it."""
    from xbridge_ros.core import kernels

    assert kernels._frozen_afferent_digest() == kernels.AFFERENT_CODE_DIGEST
    assert kernels._flush_stale_cache() is False
    flushed = []

    class FakeCache:
        def flush(self):
            flushed.append(1)

    for obj in vars(kernels).values():
        if hasattr(obj, "_cache") and hasattr(obj, "py_func"):
            monkeypatch.setattr(obj, "_cache", FakeCache())
    monkeypatch.setattr(kernels, "AFFERENT_CODE_DIGEST", kernels.AFFERENT_CODE_DIGEST + 1)
    assert kernels._flush_stale_cache() is True and flushed


def test_batch_run_held_equals_steps_through_slack_and_the_minimum_length(backend):
    from xbridge_ros.core.model import HalfSarcomere, HalfSarcomereBatch

    params = [preset("skeletal_fast"), preset("thesis"), preset("thesis_passive")]
    a, b = HalfSarcomereBatch(params), HalfSarcomereBatch(params)
    one, blk = HalfSarcomere("skeletal_fast"), HalfSarcomere("skeletal_fast")
    L = np.array([1160.0, 1160.0, 1160.0])
    slack = np.zeros(3)
    for k in range(80):
        fa = np.array([1.0, 0.6, 0.3]) if k < 50 else np.array([0.0, 0.1, 0.2])
        L = L - (np.array([25.0, 8.0, 3.0]) if 20 <= k < 40 else 0.0)  # fast: slack
        L = np.maximum(L, 700.0)  # below the minimum length (815 nm) for the first cell
        for _ in range(SUB):
            ref = a.step(DT, fa, L)
            slack += ref.slack
        got = b.run_held(DT, fa, L, SUB)
        assert np.array_equal(got[-1], ref.hs_length)
        r1 = None
        for _ in range(SUB):
            r1 = one.step(DT, float(fa[0]), float(L[0]))
        r2, lengths = blk.run_held(DT, float(fa[0]), float(L[0]), SUB)
        assert r2 == r1 and lengths[-1] == r1.hs_length
    assert np.all(slack > 100)  # slack phases in every cell (and the 815 nm floor in cell 0)
    _equal(b.get_state(), a.get_state())
    _equal(blk.get_state(), one.get_state())
    for f in ("force", "force_active", "f_bound", "hs_length", "cmd_length", "f_act",
              "slack"):
        assert np.array_equal(getattr(b.last, f), getattr(a.last, f)), f
    assert b.last.time_s == a.last.time_s and blk.last == one.last


@pytest.mark.skipif(not numba_available(), reason="needs numba")
def test_compiled_afferent_rates_give_the_numpy_floats():
    from xbridge_ros.core import kernels
    from xbridge_ros.core.spindle import AFFERENT_FIELDS, SpindleParams, afferent_rates

    rng = np.random.default_rng(3)
    n = 4000
    k = np.array([[getattr(SpindleParams(), f)] * n for f in AFFERENT_FIELDS])
    k *= rng.uniform(0.5, 1.5, size=k.shape)
    F_bag = rng.uniform(-2e4, 2e5, n)
    F_chain = rng.uniform(-2e4, 2e5, n)
    yank = rng.normal(0.0, 3e6, n)
    ref = afferent_rates(F_bag, F_chain, yank, k)
    got = kernels.afferent_rates(F_bag, F_chain, yank, k)
    for r, g in zip(ref, got):
        assert np.array_equal(r, g)
    assert np.any(ref[3] == 0.0) and np.any(ref[3] > 0.0)  # both sides of the rectifier
