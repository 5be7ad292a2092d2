"""One validation module for every model's inputs, one backend interface, shared numerics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from xbridge_ros.core import (
    HalfSarcomere,
    HalfSarcomereBatch,
    ModelInputError,
    backends,
    numerics,
    preset,
    validation,
)
from xbridge_ros.core.activation import CalciumActivation
from xbridge_ros.core.driver import DriverConfig, MuscleDriver
from xbridge_ros.core.force_control import ForceControlledHalfSarcomere
from xbridge_ros.core.model import numba_available
from xbridge_ros.core.mtu import MuscleTendonUnit, TendonParams
from xbridge_ros.core.spindle import Spindle

needs_numba = pytest.mark.skipif(not numba_available(), reason="numba is not installed")


def _steppers():
    """name -> step(dt_s, f_act) of every model that takes a time step and an activation."""
    hs = HalfSarcomere()
    fc = ForceControlledHalfSarcomere()
    bare = MuscleTendonUnit()
    mtu = MuscleTendonUnit(tendon=TendonParams.degroote2016(0.01, 1.62))
    return {
        "HalfSarcomere": lambda dt, a: hs.step(dt, a, 1160.0),
        "ForceControlledHalfSarcomere": lambda dt, a: fc.step(dt, a, 1e4),
        "MuscleTendonUnit (no tendon)": lambda dt, a: bare.step(dt, a, 1160e-9),
        "MuscleTendonUnit": lambda dt, a: mtu.step(dt, a, mtu.rest_mtu_length_m),
    }


@pytest.mark.parametrize("dt, message", [
    (float("nan"), "dt_s=nan must be a finite time step > 0 s"),
    (-1e-3, "dt_s=-0.001 must be a finite time step > 0 s"),
    ("1 ms", "dt_s='1 ms' is not a number"),
])
def test_every_model_words_a_bad_time_step_the_same(dt, message):
    for name, step in _steppers().items():
        with pytest.raises(ModelInputError) as err:
            step(dt, 0.5)
        assert str(err.value) == message, name
    with pytest.raises(ModelInputError) as err:
        CalciumActivation().step(dt, 1e-6)
    assert str(err.value) == message


@pytest.mark.parametrize("f_act", [1.5, -0.1, float("nan"), "high"])
def test_every_model_names_a_bad_activation(f_act):
    for name, step in _steppers().items():
        with pytest.raises(ModelInputError, match=r"^f_act=") as err:
            step(1e-3, f_act)
        text = str(err.value)
        assert "np.float64" not in text, name
        assert text.endswith("must be finite and in [0, 1]") or \
            text.endswith("is not a number"), (name, text)


def test_length_force_and_calcium_inputs_are_named_with_units():
    with pytest.raises(ModelInputError, match=r"^cmd_length_nm=-5.0 \(cell 0\) must be a "
                                              r"finite length > 0 nm$"):
        HalfSarcomere().step(1e-3, 0.5, -5.0)
    with pytest.raises(ModelInputError, match=r"^mtu_length_m=0.0 must be a finite length "
                                              r"> 0 m$"):
        MuscleTendonUnit().step(1e-3, 0.5, 0.0)
    with pytest.raises(ModelInputError, match=r"^force_cmd_N_per_m2=inf must be finite$"):
        ForceControlledHalfSarcomere().step(1e-3, 0.5, float("inf"))
    with pytest.raises(ModelInputError, match=r"^calcium_M=-1e-06 must be a finite "
                                              r"concentration >= 0 mol/L$"):
        CalciumActivation().step(1e-3, -1e-6)
    with pytest.raises(ModelInputError, match=r"^gamma_static=2.0 \(spindle 0\) must be "
                                              r"finite and in \[0, 1\]$"):
        Spindle().step(1e-3, 1160.0, 0.0, 2.0)


def test_driver_commands_use_the_same_checks_with_their_names():
    drv = MuscleDriver(DriverConfig(mode="mtu"))
    cases = {
        "activation": (1.5, "command activation=1.5 must be finite and in [0, 1]"),
        "mtu_length_m": (-1.0, "command mtu_length_m=-1.0 must be a finite length > 0 m"),
    }
    for name, (value, message) in cases.items():
        with pytest.raises(ModelInputError) as err:
            drv.step(1e-3, {name: value})
        assert str(err.value) == message
    with pytest.raises(ModelInputError, match="command activation=True is not a number"):
        drv.step(1e-3, {"activation": True})
    ca = MuscleDriver(DriverConfig(activation="calcium"))
    with pytest.raises(ModelInputError, match="command calcium_M=-1.0 must be a finite "
                                              "concentration >= 0 mol/L"):
        ca.step(1e-3, {"calcium_M": -1.0})
    with pytest.raises(ModelInputError, match="command length_cmd_nm=nan must be a finite "
                                              "length > 0 nm"):
        ca.step(1e-3, {"length_cmd_nm": float("nan")})
    assert drv.step_count == 0 and ca.step_count == 0


def test_validation_functions_return_floats_and_refuse_arrays():
    assert validation.time_step_s(np.float64(1e-3)) == 1e-3
    assert type(validation.fraction(1, "f")) is float
    with pytest.raises(ModelInputError, match="x=True is not a number"):
        validation.fraction(True, "x", allow_bool=False)
    with pytest.raises(ModelInputError, match=r"f_act=\[1.0, 1.0\] must be a scalar"):
        validation.scalar([1.0, 1.0], "f_act")
    with pytest.raises(ModelInputError, match="has 2 values, the batch has 3 cells"):
        validation.vector([1.0, 2.0], "L", 3)
    with pytest.raises(ModelInputError, match=r"f_act=2.0 \(step 1, cell 0\)"):
        validation.check_series(np.array([[0.5], [2.0]]), np.full((2, 1), 1160.0))


# ------------------------------------------------------------------- backends
@pytest.mark.parametrize("backend", ["numpy", pytest.param("numba", marks=needs_numba)])
def test_backends_share_one_interface(backend):
    cells = backends.CellConstants([preset("thesis")] * 2)
    impl = backends.make_backend(backend, cells)
    assert impl.name == backend
    n = np.zeros((2, cells.x_nm.size))
    impl.load(n, np.full(2, 1160.0), np.full(2, 1160.0), np.zeros(2))
    out = impl.step(1e-3, np.ones(2), np.array([1160.0, 1150.0]))
    assert len(out) == len(numerics.OUT_NAMES) and out[-1].dtype == bool  # slack
    assert list(impl.L) == [1160.0, 1150.0] and list(impl.L_cmd) == [1160.0, 1150.0]
    res = impl.run(1e-3, np.ones((3, 2)), np.full((3, 2), 1150.0))
    assert all(res[k].shape == (3, 2) for k in numerics.OUT_NAMES)
    assert res["slack"].dtype == bool
    # a multi-cell backend has no single-cell fast path
    impl.prepare_step_one(1e-3)
    assert impl.step_one(1e-3, 1.0, 1150.0) == backends.NOT_STEPPED
    one = backends.make_backend(backend, backends.CellConstants([preset("thesis")]))
    one.load(n[:1], np.full(1, 1160.0), np.full(1, 1160.0), np.zeros(1))
    assert one.step_one(1e-3, 1.0, 1155.0) == backends.NOT_STEPPED  # not prepared
    one.prepare_step_one(1e-3)
    r = one.step_one(1e-3, 1.0, 1155.0)
    if backend == "numba":  # one kernel call, in place
        assert r[0] == numerics.OK and r[6] == 1155.0 and one.L[0] == 1155.0
        assert r[9] == 1e-3
        assert one.step_one(1e-3, 1.5, 1155.0)[0] == numerics.BAD_INPUT
        assert one.step_one(1e-3, "x", 1155.0) == backends.NOT_STEPPED
        assert one.step_one([1e-3], 1.0, 1155.0) == backends.NOT_STEPPED
        assert one.L[0] == 1155.0
    else:
        assert r == backends.NOT_STEPPED and one.L[0] == 1160.0


@pytest.mark.parametrize("backend", ["numpy", pytest.param("numba", marks=needs_numba)])
def test_step_single_is_the_batch_step_of_one_cell(backend):
    a, b = HalfSarcomereBatch(backend=backend), HalfSarcomereBatch(backend=backend)
    for k in range(60):
        cmd = 1160.0 - 0.3 * k
        ra = a.step_single(1e-3, 1.0, cmd)
        rb = b.step(1e-3, 1.0, cmd).cell(0)
        assert ra == rb
    assert a.get_state()["time_s"] == b.get_state()["time_s"]
    assert a.last.cell(0) == b.last.cell(0)
    with pytest.raises(ModelInputError, match="one-cell batch, this one has 2 cells"):
        HalfSarcomereBatch(n_cells=2, backend=backend).step_single(1e-3, 1.0, 1160.0)


@needs_numba
def test_kernel_cache_compiled_against_other_numerics_is_flushed(monkeypatch):
    from xbridge_ros.core import kernels

    assert kernels._frozen() == numerics.fingerprint()
    assert kernels._flush_stale_cache() is False
    flushed = []

    class FakeCache:
        def __init__(self, name):
            self.name = name

        def flush(self):
            flushed.append(self.name)

    dispatchers = {name: obj for name, obj in vars(kernels).items()
                   if hasattr(obj, "_cache") and hasattr(obj, "py_func")}
    assert {"step_one", "step_cells", "run_cells", "_find_zero", "_frozen"} <= set(dispatchers)
    for name, d in dispatchers.items():
        monkeypatch.setattr(d, "_cache", FakeCache(name))
    monkeypatch.setattr(kernels, "fingerprint", lambda: numerics.fingerprint()[:-1] + (99,))
    assert kernels._flush_stale_cache() is True
    assert sorted(flushed) == sorted(dispatchers)
    # at import the check runs after every kernel exists and before step_one compiles
    src = Path(kernels.__file__).read_text()
    check_at = src.index("CACHE_WAS_STALE = _flush_stale_cache()")
    assert max(src.rindex("@_jit"), src.rindex("@_inline"),
               src.index("step_one = _jit(_step_one)")) < check_at
    assert check_at < src.index("step_one.compile(STEP_ONE_SIGNATURE)")
    assert "njit(" not in src[src.index("def _inline"):check_at].replace("njit(cache", "")


def test_the_constants_array_is_packed_once_for_both_layouts():
    cells = backends.CellConstants([preset("thesis"), preset("thesis_passive")])
    decay, gain = cells.kinetics(1e-3)
    C = numerics.pack_constants(cells, 1e-3, decay, gain)
    nb = cells.x_nm.size
    assert C.shape == (2, numerics.C_XV + 3 * nb)
    assert list(C[:, numerics.P_PCODE]) == [0.0, 1.0]
    assert list(C[:, numerics.P_FTOL]) == [1e-6, 1e-6]
    assert list(C[:, numerics.P_DT]) == [1e-3, 1e-3]
    np.testing.assert_array_equal(C[:, numerics.C_XV:numerics.C_XV + nb], cells.xv)
    assert np.all(C[:, numerics.C_XV + 2 * nb:] >= 0)
    S = numerics.pack_state(np.ones((2, nb)), np.array([1.0, 2.0]), np.array([3.0, 4.0]),
                            np.array([0.5, 0.25]))
    assert list(S[:, numerics.S_L]) == [1.0, 2.0] and list(S[:, numerics.S_FACT]) == [0.5, 0.25]
    assert np.all(S[:, numerics.S_OK] == 0.0)
