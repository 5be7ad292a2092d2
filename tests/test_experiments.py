"""The thesis's experiments at reduced size: their summary figures hold the thesis's results."""

import io
import json

import numpy as np
import pytest

from xbridge_ros.cli.main import main
from xbridge_ros.core.hill import HillMuscle
from xbridge_ros.experiments.thesis import EXPERIMENTS, Progress, run_all, run_experiment

L0 = 1160.0


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("experiments")


@pytest.fixture(scope="module")
def runs(out_dir):
    return {name: run_experiment(name, out_dir, quick=True, progress=False)
            for name in EXPERIMENTS}


# ------------------------------------------------------------------ force-length
def test_force_length_zeros_plateau_and_slopes(runs):
    s = runs["force_length"].summary
    for a in ("1", "0.5"):
        fl = s["by_activation"][a]
        # zero active force at <= 620 nm and >= 1935 nm, and not just inside
        assert fl["last_zero_force_length_below_L0_nm"] == 620.0
        assert fl["first_nonzero_force_length_below_L0_nm"] <= 640.0
        assert fl["first_zero_force_length_above_L0_nm"] == 1935.0
        assert fl["last_nonzero_force_length_above_L0_nm"] >= 1920.0
        assert fl["ascending_zero_crossing_nm"] == pytest.approx(620.0, abs=0.5)
        assert fl["descending_zero_crossing_nm"] == pytest.approx(1935.0, abs=0.5)
        assert fl["plateau_nm"] == [1120.0, 1200.0]
        assert fl["ascending_over_descending_slope"] == pytest.approx(1.47, abs=0.005)
    full = s["by_activation"]["1"]
    assert full["force_at_L0_N_per_m2"] == pytest.approx(1.62e5, rel=0.01)
    assert full["f_bound_at_L0"] == pytest.approx(0.974, abs=0.001)
    half = s["activation_half_over_full"]
    assert half["min"] == pytest.approx(0.5, abs=0.002)
    assert half["max"] == pytest.approx(0.5, abs=0.002)


def test_force_length_readouts_zero_outside_overlap(runs):
    run = runs["force_length"]
    L = np.array([v["length_nm"] for v in run.expansion.values])
    F = run.readouts["force"]
    assert np.all(np.abs(F[(L <= 620) | (L >= 1935)]) < 1e-6)
    assert np.all(F[(L > 620) & (L < 1935)] > 0)


# --------------------------------------------------------------- force-velocity
def test_force_velocity_order_vmax_and_offset(runs):
    run = runs["force_velocity"]
    s = run.summary
    assert s["passive_offset_N_per_m2"] > 0
    fv1, fv5 = s["by_activation"]["1"], s["by_activation"]["0.5"]
    for fv in (fv1, fv5):
        assert fv["lengthening_above_isometric_above_shortening"]
        assert fv["max_lengthening_force_N_per_m2"] > fv["isometric_force_N_per_m2"]
        assert 0 < fv["max_shortening_velocity_L0_per_s"] < 8
        # fast shortening drives bridge force negative; total force never below zero
        assert fv["min_bridge_force_N_per_m2"] < -1e4
        assert fv["min_total_force_N_per_m2"] >= -1e-6
        assert fv["hill_max_shortening_velocity_L0_per_s"] == pytest.approx(
            HillMuscle().max_shortening_velocity_L0_per_s(1.0))
    # Vmax changes with activation in the cross-bridge model, not in the Hill-type one;
    # the shift comes from the constant offset P: bridge force is proportional to
    # activation, so the bridges' own zero crossing is the same at both activations
    assert fv5["bridge_zero_velocity_L0_per_s"] == pytest.approx(
        fv1["bridge_zero_velocity_L0_per_s"], rel=0.02)
    assert fv1["bridge_zero_velocity_L0_per_s"] < fv1["max_shortening_velocity_L0_per_s"]
    assert abs(fv1["max_shortening_velocity_L0_per_s"]
               - fv5["max_shortening_velocity_L0_per_s"]) > 0.02
    hill = HillMuscle()
    assert hill.max_shortening_velocity_L0_per_s(1.0) == pytest.approx(
        hill.max_shortening_velocity_L0_per_s(0.5))
    # the bridges' isometric force at 1392 nm halves with activation
    assert fv5["isometric_bridge_force_N_per_m2"] == pytest.approx(
        0.5 * fv1["isometric_bridge_force_N_per_m2"], rel=1e-3)
    # over the whole traces total force stays >= 0 while bridge force goes negative
    assert run.outputs["force"].min() >= -1e-6
    assert run.outputs["force_active"].min() < 0


def test_force_velocity_reads_at_1392(runs):
    run = runs["force_velocity"]
    e = run.expansion
    for i in range(e.n_variants):
        assert e.cmd_length[e.row_at(i, "ramp", 0.5), i] == pytest.approx(1392.0)
    not_slack = run.readouts["slack"] == 0
    np.testing.assert_allclose(run.readouts["hs_length"][not_slack], 1392.0)


# --------------------------------------------------------------------- ramp-hold
def test_ramp_hold_constant_velocity(runs):
    s = runs["ramp_hold_velocity"].summary
    np.testing.assert_allclose(s["velocity_nm_per_s"], 100.0)
    assert s["end_length_nm"][0] == pytest.approx(1180) and s["end_length_nm"][-1] == \
        pytest.approx(1360)
    # the traces coincide while all are stretching; stretch force above isometric
    assert s["max_spread_during_common_stretch_N_per_m2"] < 1e-6
    assert min(s["peak_force_N_per_m2"]) > 1.5 * s["isometric_force_N_per_m2"]
    # the final force falls with the end length (less overlap)
    assert np.all(np.diff(s["final_force_N_per_m2"]) < 0)


def test_ramp_hold_fixed_length(runs):
    s = runs["ramp_hold_length"].summary
    np.testing.assert_allclose(s["end_length_nm"], 1360.0)
    v = np.array(s["velocity_nm_per_s"])
    assert v[0] == pytest.approx(200) and v[-1] == pytest.approx(66.67, abs=0.01)
    # faster stretches reach higher peaks
    assert np.all(np.diff(s["peak_force_N_per_m2"]) < 0)


# -------------------------------------------------------------------- small steps
def test_small_steps_elastic_drop_and_recovery(runs):
    run = runs["small_steps"]
    s = run.summary
    assert s["passive_offset_N_per_m2"] > 0
    assert s["max_f_bound_change_during_step"] < 1e-6
    assert s["force_drop_per_nm_N_per_m2"] == pytest.approx(
        s["expected_drop_per_nm_N_per_m2"], rel=1e-3)
    np.testing.assert_allclose(s["force_drop_N_per_m2"],
                               np.array(s["step_nm"]) * s["force_drop_per_nm_N_per_m2"],
                               rtol=1e-3)
    assert all(0.3 < r < 1.0 for r in s["recovered_fraction_at_end"])
    # the largest step takes bridge force below zero without slack
    assert s["min_bridge_force_N_per_m2"] < 0
    assert s["min_total_force_N_per_m2"] > 0
    assert not s["slack_after_step"]
    e, o = run.expansion, run.outputs
    for i in range(e.n_variants):
        k = e.row_at(i, "step", 1.0)
        assert o["force_active"][k + 20, i] > o["force_active"][k, i]  # recovers


# ------------------------------------------------------------------------ history
def test_history_short_range_stiffness(runs):
    s = runs["history"].summary
    first, second = s["peak_excess_first_N_per_m2"], s["peak_excess_second_N_per_m2"]
    third = np.array(s["peak_excess_third_N_per_m2"])
    assert first > 0.01 * s["initial_peak_first_N_per_m2"]
    assert second < 1e-3 * first
    assert third[0] < 1e-3 * first
    assert s["third_regains_monotonically"]
    assert np.all(np.diff(third) >= 0) and np.all(np.diff(s["initial_peak_third_N_per_m2"]) >= 0)
    assert third[-1] == pytest.approx(first, rel=0.02)
    # once it starts (when the slack left by the second release has ended) the peak
    # rises strictly with every longer rest, not in one jump to the plateau
    rising = third[third > 0]
    assert rising.size >= 2 and np.all(np.diff(rising) > 0)
    assert rising[0] < 0.999 * first
    assert s["rest_s"][-1] == 10.0


# ------------------------------------------------------------------- files and CLI
def test_files_written_and_nonempty(runs, out_dir):
    for name in EXPERIMENTS:
        for suffix in (".csv", "_traces.csv", ".png"):
            p = out_dir / f"{name}{suffix}"
            assert p.is_file() and p.stat().st_size > 500, p
        png = (out_dir / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out_dir / f"{name}.png").stat().st_size < 300_000
    header = (out_dir / "force_length.csv").read_text().splitlines()
    assert any(line.startswith("variant,label,f_act,length_nm,force_N_per_m2")
               for line in header)


def test_run_all_summary_json(tmp_path):
    summary = run_all(tmp_path, ("small_steps", "demo"), quick=True, progress=False)
    data = json.loads((tmp_path / "summary.json").read_text())
    assert set(data) == {"small_steps", "demo", "_meta"}
    assert data["small_steps"]["force_drop_per_nm_N_per_m2"] == pytest.approx(
        summary["small_steps"]["force_drop_per_nm_N_per_m2"])
    assert data["demo"]["readouts"]["slack_in_release"] == [1.0]
    # running one more experiment updates, not replaces, the summary
    run_all(tmp_path, ("ramp_hold_velocity",), quick=True, progress=False)
    data = json.loads((tmp_path / "summary.json").read_text())
    assert {"small_steps", "demo", "ramp_hold_velocity"} <= set(data)


def test_cli_experiment(tmp_path, capsys):
    assert main(["experiment", "small_steps", "--quick", "--out", str(tmp_path),
                 "--no-progress"]) == 0
    assert (tmp_path / "small_steps.png").stat().st_size > 0
    assert "small_steps: 3 variant(s)" in capsys.readouterr().out
    assert main(["experiment", "no_such", "--out", str(tmp_path)]) == 2
    assert "no protocol 'no_such'" in capsys.readouterr().err


def test_progress_bar_after_one_second():
    stream = io.StringIO()
    bar = Progress(10, "x", stream=stream, min_seconds=0.0)
    bar.update(5)
    bar.update(10)
    bar.close()
    assert "x: 50%" in stream.getvalue() and "x: 100%" in stream.getvalue()
    quiet = io.StringIO()
    bar = Progress(10, "y", stream=quiet, min_seconds=60.0)
    bar.update(10)
    bar.close()
    assert quiet.getvalue() == ""
