"""Both backends against the golden outputs of the numpy model from before issue #7.

``tests/data/golden_model.npz`` holds, for every test protocol, the inputs and the
outputs of the numpy model as it stood before the compiled backend was added
(``tests/data/make_golden.py``). Every backend must reproduce them to rounding.

Tolerance (``_check``), per output column c with scale S_c = max(1, max |golden c|):

* everywhere: |out - golden| <= 1e-12 S_c (relative rounding of the sums over bins);
* plus, once a cell has been slack: the slack length is a root found to
  ROOT_TOLERANCE_NM (1e-10 nm), and in slack the length is free, so at most one
  root tolerance per slack step so far accumulates: a length allowance
  dL_k = ROOT_TOLERANCE_NM * (1 + slack steps up to k), nm, added to hs_length,
  dL_k * (K + passive stiffness bound) to the forces (K = force_per_nm_N_per_m2),
  and dL_k * 0.01 nm^-1 to f_bound and f_overlap (overlap changes 0.002 per nm);
* the slack flag and the step count exactly.

The golden file records the floats of the machine that made it (its fingerprint was not
stored), and the last bits of a float are the processor's choice as much as the code's:
numpy picks its SIMD ``exp`` and summation kernels from the processor's features (AVX-512
or not), numba compiles for the host CPU. So the golden comparison is a tolerance on every
machine. The numpy backend reproduced the file bit for bit on the machine that made it and
differs by about 1e-13 relative on an AMD EPYC without AVX-512; the numba backend differs
by about 1e-15 relative on protocols that never go slack and by up to ~1e-8 nm in length in
long slack phases (history), inside the allowance. Bit-identity is checked where it can
hold, on the running machine against itself: a run against a loop of steps, a state
round trip, and (tests/test_replay.py) a recording against its replay.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from xbridge_ros.core import model as model_mod
from xbridge_ros.core.model import (
    BACKEND_ENV,
    ROOT_TOLERANCE_NM,
    HalfSarcomere,
    HalfSarcomereBatch,
    numba_available,
    resolve_backend,
)
from xbridge_ros.core.params import HalfSarcomereParams, ParameterError, preset
from xbridge_ros.core.simulate import simulate

GOLDEN = np.load(Path(__file__).parent / "data" / "golden_model.npz")
PROTOCOLS = sorted({key.split("/")[0] for key in GOLDEN.files})
COLUMNS = ("force", "force_active", "force_passive", "f_bound", "f_overlap", "hs_length",
           "slack")
HAVE_NUMBA = numba_available()
needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed")
BACKEND_PARAMS = ["numpy", pytest.param("numba", marks=needs_numba)]


def _protocol(name: str, slack_rules: str = "recorded"):
    """(params, dt, f_act, cmd, initial length) of a golden protocol.

    The golden params predate the slack force tolerance and unloaded rule (MODEL_SPEC
    "Slack"): ``"recorded"`` reads them as every old record is read, the missing keys
    pinned to :meth:`HalfSarcomereParams.slack_rules_off`; ``"defaults"`` gives them the
    present defaults."""
    base = HalfSarcomereParams.slack_rules_off() if slack_rules == "recorded" else {}
    params = [HalfSarcomereParams.from_dict({**base, **json.loads(s)})
              for s in GOLDEN[f"{name}/params"]]
    return (params, float(GOLDEN[f"{name}/dt"]), GOLDEN[f"{name}/f_act"],
            GOLDEN[f"{name}/cmd"], GOLDEN[f"{name}/initial_length"])


def _batch(name: str, backend: str) -> HalfSarcomereBatch:
    params, _, _, _, L_init = _protocol(name)
    return HalfSarcomereBatch(params, initial_length_nm=L_init, backend=backend)


def _stiffness_bound(params) -> np.ndarray:
    """Upper bound of |dF/dL| for each cell, N m^-2 nm^-1 (bridges plus passive)."""
    out = []
    for p in params:
        k = p.force_per_nm_N_per_m2
        if p.passive_mode == "linear":
            k += p.k_passive_N_per_m2_per_nm
        elif p.passive_mode == "exponential":
            k += p.passive_sigma_N_per_m2 / p.passive_length_scale_nm * 10.0
        out.append(k)
    return np.array(out)


def _check(name: str, out: dict, params) -> None:
    """Assert out equals the golden outputs of protocol name to the module's tolerance."""
    slack_ref = GOLDEN[f"{name}/slack"]
    np.testing.assert_array_equal(out["slack"], slack_ref, err_msg=f"{name}: slack flag")
    dL = ROOT_TOLERANCE_NM * (1.0 + np.cumsum(slack_ref, axis=0))
    dL = np.where(np.cumsum(slack_ref, axis=0) > 0, dL, 0.0)  # never slack: no allowance
    allowance = {
        "hs_length": dL, "f_bound": 1e-2 * dL, "f_overlap": 1e-2 * dL,
        **{c: dL * _stiffness_bound(params)[None, :]
           for c in ("force", "force_active", "force_passive")},
    }
    for c in COLUMNS[:-1]:
        ref = GOLDEN[f"{name}/{c}"]
        tol = 1e-12 * max(1.0, float(np.max(np.abs(ref)))) + allowance[c]
        err = np.abs(out[c] - ref)
        k, i = np.unravel_index(np.argmax(err - tol), err.shape)
        assert np.all(err <= tol), (
            f"{name}: {c} step {k} cell {i} differs by {err[k, i]:.3g} > {tol[k, i]:.3g}")


@pytest.mark.parametrize("backend", BACKEND_PARAMS)
@pytest.mark.parametrize("name", PROTOCOLS)
def test_run_reproduces_golden_outputs(name, backend):
    params, dt, fa, cmd, _ = _protocol(name)
    b = _batch(name, backend)
    out = b.run(dt, fa, cmd)
    _check(name, out, params)
    assert b.step_count == fa.shape[0]
    n_ref = GOLDEN[f"{name}/n_final"]
    assert np.max(np.abs(b.bound_distribution - n_ref)) <= 1e-9


@pytest.mark.parametrize("backend", BACKEND_PARAMS)
@pytest.mark.parametrize("name", PROTOCOLS)
def test_run_equals_a_loop_of_step_bit_for_bit(name, backend):
    params, dt, fa, cmd, _ = _protocol(name)
    if backend == "numpy":  # the first 400 steps (a slack onset in fast_shortening)
        fa, cmd = fa[:400], cmd[:400]
    a, b = _batch(name, backend), _batch(name, backend)
    out = a.run(dt, fa, cmd)
    for k in range(fa.shape[0]):
        r = b.step(dt, fa[k], cmd[k])
        for c in COLUMNS:
            np.testing.assert_array_equal(getattr(r, c), out[c][k], err_msg=f"{c} step {k}")
    np.testing.assert_array_equal(a.bound_distribution, b.bound_distribution)
    assert a.time_s == b.time_s


@pytest.mark.parametrize("backend", BACKEND_PARAMS)
def test_single_cell_step_equals_run_and_golden(backend):
    # HalfSarcomere.step has its own fast path (numba: one kernel call per step)
    name = "history"
    params, dt, fa, cmd, L_init = _protocol(name)
    hs = HalfSarcomere(params[0], float(L_init[0]), backend=backend)
    T = fa.shape[0] if backend == "numba" else 1800  # numpy: the first slack phase
    rows = [hs.step(dt, float(fa[k, 0]), float(cmd[k, 0])) for k in range(T)]
    ref = HalfSarcomere(params[0], float(L_init[0]), backend=backend).run(
        dt, fa[:T, 0], cmd[:T, 0])
    for c in COLUMNS:
        np.testing.assert_array_equal([getattr(r, c) for r in rows], ref[c], err_msg=c)
    assert [r.time_s for r in rows] == list(ref["t"])
    np.testing.assert_array_equal(hs.last.force, ref["force"][-1])
    assert any(r.slack for r in rows) and not all(r.slack for r in rows)


@needs_numba
def test_numpy_and_numba_agree_on_a_fresh_random_protocol():
    rng = np.random.default_rng(20261214)
    cells = [preset("thesis"), preset("thesis_passive"),
             preset("thesis").replace(passive_offset_N_per_m2=1.5e4)] * 3
    T = 600
    cmd = 1200.0 + np.cumsum(rng.normal(0.0, 3.0, (T, len(cells))), axis=0)
    cmd[300:330] -= np.linspace(0.0, 120.0, 30)[:, None] * rng.uniform(0.3, 1.0, len(cells))
    fa = np.clip(0.7 + np.cumsum(rng.normal(0.0, 0.03, (T, len(cells))), axis=0), 0.0, 1.0)
    outs = [HalfSarcomereBatch(cells, initial_length_nm=1200.0, backend=be).run(1e-3, fa, cmd)
            for be in ("numpy", "numba")]
    a, b = outs
    np.testing.assert_array_equal(a["slack"], b["slack"])
    assert a["slack"].any()
    dL = ROOT_TOLERANCE_NM * (1.0 + np.cumsum(a["slack"], axis=0))
    assert np.all(np.abs(b["hs_length"] - a["hs_length"]) <= 1e-9 + dL)
    K = _stiffness_bound(cells)[None, :]
    assert np.all(np.abs(b["force"] - a["force"]) <= 1e-12 * 2e5 + dL * K)
    assert np.all(np.abs(b["f_bound"] - a["f_bound"]) <= 1e-12 + 1e-2 * dL)


@pytest.mark.parametrize("backend", BACKEND_PARAMS)
def test_get_state_set_state_continue_bit_identically(backend):
    name = "fast_shortening"  # slack, passive, offsets: every branch of the step
    _, dt, fa, cmd, _ = _protocol(name)
    k0 = 320  # in the middle of the fast releases, cells slack
    ref = _batch(name, backend)
    ref.run(dt, fa[:k0], cmd[:k0])
    state = ref.get_state()
    tail = ref.run(dt, fa[k0:k0 + 150], cmd[k0:k0 + 150])
    other = _batch(name, backend)
    other.run(dt, fa[:40], cmd[:40] - 7.0)  # a different history, then overwritten
    other.set_state(state)
    again = other.run(dt, fa[k0:k0 + 150], cmd[k0:k0 + 150])
    assert tail["slack"][0].any()
    for c in COLUMNS + ("t",):
        np.testing.assert_array_equal(again[c], tail[c], err_msg=c)
    np.testing.assert_array_equal(other.bound_distribution, ref.bound_distribution)


@pytest.mark.parametrize("backend", BACKEND_PARAMS)
def test_single_cell_state_round_trip_mid_slack(backend):
    hs = HalfSarcomere(backend=backend)
    for _ in range(400):
        hs.step(1e-3, 1.0, 1392.0)
    for k in range(10):
        hs.step(1e-3, 1.0, 1392.0 - 9.28 * (k + 1))
    assert hs.last.slack
    state = hs.get_state()
    a = [hs.step(1e-3, 1.0, 1300.0 - 9.28 * k) for k in range(20)]
    hs2 = HalfSarcomere(backend=backend)
    hs2.set_state(state)
    b = [hs2.step(1e-3, 1.0, 1300.0 - 9.28 * k) for k in range(20)]
    assert a == b


# ------------------------------------------------------------------ backend choice
def test_resolve_backend_rejects_unknown_names(monkeypatch):
    with pytest.raises(ParameterError, match="backend='cuda'"):
        resolve_backend("cuda")
    with pytest.raises(ParameterError, match="backend"):
        HalfSarcomere(backend="fortran")
    monkeypatch.setenv(BACKEND_ENV, "gpu")
    with pytest.raises(ParameterError, match=f"{BACKEND_ENV}='gpu'"):
        resolve_backend("auto")


def test_environment_variable_chooses_what_auto_means(monkeypatch):
    monkeypatch.setenv(BACKEND_ENV, "numpy")
    assert resolve_backend() == "numpy"
    assert HalfSarcomere().backend == "numpy"
    assert HalfSarcomereBatch(n_cells=3).backend == "numpy"
    assert resolve_backend("numba" if HAVE_NUMBA else "numpy") == (
        "numba" if HAVE_NUMBA else "numpy")  # an explicit choice beats the variable
    monkeypatch.setenv(BACKEND_ENV, "numba")
    if HAVE_NUMBA:
        assert HalfSarcomere().backend == "numba"
    else:
        with pytest.raises(ParameterError, match="numba"):
            HalfSarcomere()
    monkeypatch.delenv(BACKEND_ENV)
    assert resolve_backend() == ("numba" if HAVE_NUMBA else "numpy")


def test_without_numba_auto_falls_back_to_numpy(monkeypatch):
    # a Python where "import numba" fails: find_spec sees None in sys.modules
    monkeypatch.delenv(BACKEND_ENV, raising=False)
    monkeypatch.setitem(sys.modules, "numba", None)
    assert not numba_available()
    assert resolve_backend("auto") == "numpy"
    with pytest.raises(ParameterError, match="needs numba"):
        resolve_backend("numba")
    name = "small_steps"
    params, dt, fa, cmd, L_init = _protocol(name)
    out = simulate(params, dt, fa, cmd, initial_length_nm=L_init)
    _check(name, out, params)


def test_importing_the_core_does_not_import_numba():
    code = ("import sys, xbridge_ros.core, xbridge_ros.core.model, xbridge_ros.core.simulate;"
            "print('numba' in sys.modules)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True,
                         env={**os.environ, BACKEND_ENV: "numpy"})
    assert res.stdout.strip() == "False"


def test_golden_file_matches_its_generator():
    # the stored inputs are the ones make_golden.py defines (the golden outputs are not
    # regenerated here: they are the record of the model before the change)
    spec = importlib.util.spec_from_file_location(
        "make_golden", Path(__file__).parent / "data" / "make_golden.py")
    mg = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mg)
    protos = mg.protocols()
    assert sorted(protos) == PROTOCOLS
    for name, (params, dt, fa, cmd, L_init) in protos.items():
        assert [p.to_dict() for p in params] == [p.to_dict() for p in _protocol(name)[0]]
        assert dt == float(GOLDEN[f"{name}/dt"])
        np.testing.assert_array_equal(fa, GOLDEN[f"{name}/f_act"])
        np.testing.assert_array_equal(cmd, GOLDEN[f"{name}/cmd"])
        np.testing.assert_array_equal(L_init, GOLDEN[f"{name}/initial_length"])
    assert model_mod.ROOT_TOLERANCE_NM == 1e-10


@pytest.mark.parametrize("backend", BACKEND_PARAMS)
def test_fast_step_path_still_rejects_bad_input_and_accepts_numbers(backend):
    hs = HalfSarcomere(backend=backend)
    for _ in range(50):  # the fast path is active from the second step with a dt
        hs.step(1e-3, 1.0, 1160.0)
    state = hs.get_state()
    for dt, fa, cmd, name in ((1e-3, float("nan"), 1160.0, "f_act"),
                              (1e-3, 1.5, 1160.0, "f_act"),
                              (1e-3, -0.1, 1160.0, "f_act"),
                              (1e-3, 1.0, float("inf"), "cmd_length_nm"),
                              (1e-3, 1.0, -5.0, "cmd_length_nm"),
                              (1e-3, 1.0, float("nan"), "cmd_length_nm"),
                              (1e-3, [1.0, 1.0], 1160.0, "f_act"),
                              (float("nan"), 1.0, 1160.0, "dt_s"),
                              (-1e-3, 1.0, 1160.0, "dt_s")):
        with pytest.raises(model_mod.ModelInputError, match=name):
            hs.step(dt, fa, cmd)
    after = hs.get_state()
    for key in ("n", "hs_length_nm", "cmd_length_nm", "f_act"):
        np.testing.assert_array_equal(after[key], state[key])
    assert after["step_count"] == state["step_count"]
    # ints and numpy scalars are numbers too: the same step as with floats
    a = hs.step(np.float64(1e-3), np.float64(0.5), 1150)
    hs.set_state(state)
    b = hs.step(1e-3, 0.5, 1150.0)
    assert a == b and isinstance(a.f_act, float) and isinstance(a.cmd_length, float)
    assert isinstance(hs.time_s, float)
    assert hs.last == b
