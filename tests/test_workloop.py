"""Work loops (xbridge_ros.experiments.workloop): sign convention, phase dependence,
energy, protocol."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from xbridge_ros.cli.main import main
from xbridge_ros.core.protocols import load_protocol
from xbridge_ros.experiments.thesis import run_protocol
from xbridge_ros.experiments.workloop import (
    WorkLoopSpec,
    default_mtu,
    net_work_J,
    path_work_J,
    run_workloop,
    run_workloop_sweep,
    stimulus_on,
    workloop_protocol,
)
from xbridge_ros.resources import config_dir

QUICK = WorkLoopSpec(n_cycles=2, dt_s=2e-3)


def test_counter_clockwise_loop_is_positive_work():
    th = np.linspace(0.0, 2.0 * np.pi, 2001)
    L, F = np.cos(th), np.sin(th)  # counter-clockwise in (length, force)
    assert math.isclose(net_work_J(L, F), math.pi, rel_tol=1e-5)  # = enclosed area
    assert math.isclose(net_work_J(L[::-1], F[::-1]), -math.pi, rel_tol=1e-5)
    assert math.isclose(net_work_J(L[:-1], F[:-1]), math.pi, rel_tol=1e-5)  # closed for us
    # a line traversed out and back encloses nothing
    x = np.r_[np.linspace(0, 1, 50), np.linspace(1, 0, 50)]
    assert abs(net_work_J(x, 3.0 * x)) < 1e-12
    with pytest.raises(ValueError):
        net_work_J(np.zeros(3), np.zeros(4))
    # an open path: no closing segment
    assert math.isclose(path_work_J(np.array([0.0, -1.0]), np.array([2.0, 2.0])), 2.0)
    assert math.isclose(path_work_J(L, F), net_work_J(L, F))


def test_stimulus_window_wraps_round_the_cycle():
    ph = np.arange(20) / 20
    on = stimulus_on(ph, 0.9, 0.25)
    assert on.sum() == 5 and on[18] and on[19] and on[0] and on[2] and not on[3]
    assert not stimulus_on(ph, 0.3, 0.0).any()


@pytest.fixture(scope="module")
def loops():
    return {ph: run_workloop(QUICK.replace(stim_phase=ph)) for ph in (0.0, 0.5)}


def test_net_work_changes_sign_with_stimulation_phase(loops):
    # stimulated as it starts to shorten: a motor; stimulated while it is
    # stretched: a brake
    assert loops[0.0]["net_work_J"] > 0 > loops[0.5]["net_work_J"]
    assert loops[0.0]["mean_power_W"] == loops[0.0]["net_work_J"] * QUICK.frequency_hz
    for r in loops.values():
        assert r["peak_force_N"] > 0.2 * 1.62  # a real tetanic force through the tendon
        assert np.all(np.abs(r["residual_N"]) < 1e-6)  # force balance every step


def test_stimulus_drives_activation_and_calcium_loops_also_change_sign(loops):
    r = loops[0.0]
    on = r["stimulus"][:-1]  # step j uses the stimulus of its start, sample j - 1
    assert np.all(r["f_act"][1:][on] == QUICK.f_act_on) and np.all(r["f_act"][1:][~on] == 0)
    assert math.isclose(on[:r["steps_per_cycle"]].mean(), QUICK.duty_cycle, abs_tol=1e-9)
    ca = {ph: run_workloop(QUICK.replace(stim_phase=ph, activation="calcium"))["net_work_J"]
          for ph in (0.0, 0.5)}
    assert ca[0.0] > 0 > ca[0.5]


def test_without_tendon_mtu_work_is_fibre_work():
    r = run_workloop(QUICK, default_mtu(None))
    assert np.all(r["tendon_length_m"] == 0.0)
    # the fibre is the MTU wherever it is taut; shortening at 4 Hz x 50 um outruns it
    # and it falls slack (zero force) for part of each cycle
    taut = r["force_N"] > 1e-6 * 1.62  # slack steps end at ~zero force
    assert np.allclose(r["fiber_length_m"][taut], r["mtu_length_m"][taut], rtol=1e-12)
    assert not taut.all()
    # where slack, F = 0 and neither path does work; only the trapezoid edges differ
    assert np.allclose(r["work_per_cycle_J"], r["fiber_work_per_cycle_J"], rtol=1e-3)


def test_sweep_writes_files_and_cli(tmp_path, capsys):
    res = run_workloop_sweep(tmp_path, phases=(0.0, 0.5), quick=True)
    summary = json.loads((tmp_path / "workloop.json").read_text())
    assert summary["phases"] == [0.0, 0.5] and summary["best_phase"] == 0.0
    assert summary["max_net_work_J"] > 0 > summary["min_net_work_J"]
    assert (tmp_path / "workloop.png").stat().st_size > 0
    rows = (tmp_path / "workloop.csv").read_text().splitlines()
    assert rows[0].startswith("stim_phase,net_work_J") and len(rows) == 3
    assert np.allclose(res["net_work_J"], summary["net_work_J"])
    out = tmp_path / "cli"
    assert main(["experiment", "workloop", "--quick", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "stim phase 0.000: net work +" in printed
    assert len(json.loads((out / "workloop.json").read_text())["phases"]) == 4


def test_shipped_protocol_is_the_generated_one_and_its_work_changes_sign():
    shipped = yaml.safe_load((config_dir() / "protocols" / "workloop.yaml").read_text())
    assert shipped == workloop_protocol()
    run = run_protocol(load_protocol("workloop"), progress=False)
    e = run.expansion
    n = 40 * 25  # steps per cycle: 40 ramps of 25 ms at 1 ms
    work = {}
    for i, v in enumerate(e.values):
        start = e.span(i, "cycle5").start - 1  # the state at the start of the last cycle
        L = run.outputs["hs_length"][start:start + n + 1, i] * 1e-9
        F = run.outputs["force"][start:start + n + 1, i]
        assert math.isclose(e.cmd_length[start, i], 1170.0)  # longest length, phase 0
        work[v["stim_phase"]] = net_work_J(L, F)  # J m^-2 per half-sarcomere
    assert work[0.0] > 0 > work[0.5]


def test_cli_lists_the_extension_experiments_and_spindle_contract(capsys):
    import inspect

    from xbridge_ros.experiments.spindle import run_spindle_experiment

    with pytest.raises(SystemExit):
        main(["experiment", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "workloop" in text and "spindle" in text
    assert "'all' does not include the extension experiments" in text
    # xbridge experiment spindle calls run_spindle_experiment(out_dir, quick=...)
    params = inspect.signature(run_spindle_experiment).parameters
    assert list(params)[0] == "out_dir" and "quick" in params
