"""xbridge fit: recovery of known parameters, the Dask path, reports, sweeps, bad input.

ROS-free. The synthetic data are made by the model itself (HalfSarcomereBatch or a
scripted muscle_node recording) with known parameters, noise added where stated.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from xbridge_ros.cli.main import main as xbridge
from xbridge_ros.core.model import HalfSarcomereBatch
from xbridge_ros.core.params import HalfSarcomereParams, preset
from xbridge_ros.fitting import FitError, fit, load_spec, spec_from_dict
from xbridge_ros.fitting.objective import LocalEvaluator, Objective
from xbridge_ros.fitting.report import ProgressPrinter

TRUE = {"attach_rate_per_s": 320.0, "detach_base_per_s": 5.0}
DT = 1e-3
K = 2  # model steps per sample


def protocol_inputs() -> tuple[np.ndarray, np.ndarray]:
    """Per sample (f_act, cmd nm): rest, activation, hold, stretch, hold, release, hold."""
    n = 600  # samples of K * DT = 2 ms
    k = np.arange(n)
    f_act = np.where(k < 10, 0.0, 1.0)
    L = np.full(n, 1160.0)
    s = (k >= 250) & (k < 350)
    L[s] = 1160.0 + 0.2 * (k[s] - 250)
    L[k >= 350] = 1180.0
    r = (k >= 450) & (k < 500)
    L[r] = 1180.0 - 0.8 * (k[r] - 450)
    L[k >= 500] = 1140.0
    return f_act, L


def synthetic_csv(path: Path, noise_fraction: float, seed: int = 3) -> Path:
    """The model's force with TRUE parameters at the samples (zero-order hold), + noise."""
    f_act, L = protocol_inputs()
    p = preset("thesis").replace(**TRUE)
    out = HalfSarcomereBatch(p, initial_length_nm=float(L[0])).run(
        DT, np.repeat(f_act, K), np.repeat(L, K))
    F = out["force"][K - 1::K, 0]
    rng = np.random.default_rng(seed)
    F = F + noise_fraction * float(np.max(np.abs(F))) * rng.standard_normal(F.size)
    t = (np.arange(F.size) + 1) * K * DT
    with open(path, "w") as h:
        h.write("# synthetic: thesis preset with " + str(TRUE) + "\n")
        h.write("t,f_act,cmd_length,force\n")
        for row in zip(t, f_act, L, F):
            h.write(",".join(repr(float(v)) for v in row) + "\n")
    return path


def spec_dict(csv_path: Path, **fit_opts) -> dict:
    return {
        "name": "recover", "base": {"preset": "thesis"}, "dt_s": DT, "seed": 4,
        "parameters": {
            "attach_rate_per_s": {"start": 200, "min": 50, "max": 2000, "log": True},
            "detach_base_per_s": {"start": 3, "min": 0.5, "max": 50, "log": True},
        },
        "targets": [{"kind": "timeseries", "name": "trace", "csv": str(csv_path)}],
        "fit": {"global": {"popsize": 5, "maxiter": 6, "tol": 0.01},
                "local": {"loss": "linear", "max_nfev": 30}, **fit_opts},
    }


QUIET = ProgressPrinter(enabled=False)


def test_fit_recovers_known_parameters_from_noisy_model_data(tmp_path) -> None:
    """1 % noise (of the largest force) on 600 samples: both parameters within 3 %, the
    reported 1-sd uncertainty covers the error within 4 sd and is below 3 %."""
    csv_path = synthetic_csv(tmp_path / "data.csv", noise_fraction=0.01)
    spec = spec_from_dict(spec_dict(csv_path))
    rep = fit(spec, tmp_path / "out", progress=QUIET)
    for name, true in TRUE.items():
        got = rep["parameters"][name]
        assert got["value"] == pytest.approx(true, rel=0.03), (name, got)
        assert 0 < got["sd"] < 0.03 * true
        assert abs(got["value"] - true) < 4 * got["sd"] + 1e-9 * true
    # the residual rms is the noise level (1 % of the largest force, in the target's scale)
    assert rep["targets"]["trace"]["rms_error"] == pytest.approx(
        0.01 * rep["targets"]["trace"]["scale"], rel=0.15)
    # the start is clearly worse: the fit did move
    assert rep["cost"] < rep["start_cost"] / 1.5
    # outputs: params YAML loadable by HalfSarcomereParams.from_yaml, report, PNG
    p = HalfSarcomereParams.from_yaml(rep["files"]["params"])
    assert p.attach_rate_per_s == rep["parameters"]["attach_rate_per_s"]["value"]
    assert p.replace(description="") == preset("thesis").replace(
        **{k: v["value"] for k, v in rep["parameters"].items()})
    data = json.loads(Path(rep["files"]["report"]).read_text())
    assert data["wall_s"] > 0 and data["stages"]["local"]["evaluations"] > 0
    assert Path(rep["files"]["plot"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_noise_free_recording_is_fitted_exactly(tmp_path) -> None:
    """A scripted muscle_node recording (MCAP, force as N with an area) made with known
    parameters: the local fit from a 40 % wrong start returns them to 1e-4."""
    from xbridge_ros.recording.scripted import record_scripted_run

    f_act, L = protocol_inputs()
    rec = record_scripted_run(tmp_path / "run.mcap", np.column_stack([f_act, L]),
                              dt_s=DT, tick_ns=2_000_000,
                              params=preset("thesis").replace(**TRUE), area_m2=2e-4)
    d = spec_dict(tmp_path / "unused.csv")
    d["targets"] = [{"kind": "recording", "mcap": str(rec)}]
    d["parameters"]["attach_rate_per_s"]["start"] = 190
    d["fit"] = {"global": {"enabled": False}, "local": {"loss": "linear", "max_nfev": 40}}
    rep = fit(spec_from_dict(d), tmp_path / "out", progress=QUIET)
    for name, true in TRUE.items():
        assert rep["parameters"][name]["value"] == pytest.approx(true, rel=1e-4)
    assert rep["targets"]["recording"]["max_abs_error"] < 1e-3 * 1.62e5


def test_deterministic_and_population_is_one_batch_per_chunk(tmp_path, monkeypatch) -> None:
    csv_path = synthetic_csv(tmp_path / "data.csv", noise_fraction=0.01)
    spec = spec_from_dict(spec_dict(csv_path, local={"enabled": False}))
    obj = Objective(spec)
    calls = []
    real = HalfSarcomereBatch.__init__

    def counting(self, params, *a, **kw):
        calls.append(len(params))
        real(self, params, *a, **kw)

    monkeypatch.setattr(HalfSarcomereBatch, "__init__", counting)
    Z = np.array([spec.start_internal + [0.01 * i, -0.01 * i] for i in range(40)])
    R = LocalEvaluator(obj, chunk_size=16)(Z)
    assert calls == [16, 16, 8]  # 40 parameter sets in three batches, one cell each
    # each set's residuals do not depend on the batch it ran in
    assert np.array_equal(R[17], obj.residuals_chunk(Z[17:18])[0])
    monkeypatch.undo()
    a = fit(spec, tmp_path / "a", seed=9, progress=QUIET)
    b = fit(spec, tmp_path / "b", seed=9, progress=QUIET)
    assert a["cost"] == b["cost"]
    assert [v["value"] for v in a["parameters"].values()] == \
        [v["value"] for v in b["parameters"].values()]


def test_not_converged_says_so_and_writes_best_point(tmp_path, capsys) -> None:
    csv_path = synthetic_csv(tmp_path / "data.csv", noise_fraction=0.0)
    d = spec_dict(csv_path)
    d["fit"] = {"global": {"popsize": 3, "maxiter": 1}, "local": {"max_nfev": 2}}
    spec_path = tmp_path / "spec.yaml"
    spec_path.write_text(yaml.safe_dump(d))
    rc = xbridge(["fit", str(spec_path), "--out", str(tmp_path / "out"), "--seed", "1"])
    out, err = capsys.readouterr()
    assert rc == 0
    assert "NOT CONVERGED" in out and "NOT CONVERGED" in err
    assert "global: NOT converged after 1 generation" in err  # progress lines
    rep = json.loads((tmp_path / "out" / "recover_report.json").read_text())
    assert rep["converged"] is False and "did not converge" in rep["message"]
    assert rep["cost"] <= rep["start_cost"]
    p = HalfSarcomereParams.from_yaml(tmp_path / "out" / "recover_params.yaml")
    assert "NOT CONVERGED" in p.description
    assert p.attach_rate_per_s == rep["parameters"]["attach_rate_per_s"]["value"]


def test_curve_targets_measure_steady_state_not_a_transient() -> None:
    """The force-velocity target's protocol: the command reaches L0 on the last step after
    a long ramp at the target velocity; a reference cell stays isometric at L0."""
    spec = spec_from_dict({
        "base": {"preset": "thesis"}, "dt_s": 1e-3,
        "parameters": {"detach_base_per_s": {"min": 1, "max": 10}},
        "targets": [{"kind": "force_velocity", "points": [[0, 1], [0.01, 0.5], [1, 0]],
                     "max_ramp_s": 2.0}]})
    t = spec.targets[0]
    p = t.protocol(1e-3, spec.base)
    assert np.allclose(p.cmd_length_nm[-1], 1160.0)
    v = -np.diff(p.cmd_length_nm[-2:], axis=0)[0] / 1e-3
    assert v == pytest.approx([0, 11.6, 1160.0, 0.0])
    # the slow point ramps for max_ramp_s (2 s), the fast one for 100 nm
    moving = np.abs(np.diff(p.cmd_length_nm, axis=0)) > 0
    assert moving[:, 1].sum() == 2000 and moving[:, 2].sum() == round(100 / 1160 / 1e-3)
    # with the thesis rates the steady force at 0.01 L0/s is far below the 25 ms reading
    vals = Objective(spec).model_values(spec.start_internal)[0]
    assert vals[0] == pytest.approx(1.0) and 0.2 < vals[1] < 0.5
    assert vals[2] == pytest.approx(0.0, abs=1e-9)


# ----------------------------------------------------------------- bad input
def _err(d: dict) -> str:
    with pytest.raises(FitError) as e:
        spec_from_dict(d, "s.yaml", Path("."))
    msg = str(e.value)
    assert "\n" not in msg
    return msg


GOOD = {"base": {"preset": "thesis"}, "dt_s": 1e-3,
        "parameters": {"attach_rate_per_s": {"start": 200, "min": 100, "max": 400}},
        "targets": [{"kind": "force_length", "source": "degroote_fregly"}]}


def _with(**kw) -> dict:
    d = json.loads(json.dumps(GOOD))
    d.update(kw)
    return d


def test_bad_specs_give_one_line_each(tmp_path) -> None:
    assert "exclude the start value 500" in _err(_with(parameters={
        "attach_rate_per_s": {"start": 500, "min": 100, "max": 400}}))
    assert "'k_cb' is not a parameter" in _err(_with(parameters={
        "k_cb": {"min": 1, "max": 2}}))
    assert "cannot be fitted" in _err(_with(parameters={"dx_nm": {"min": 0.1, "max": 1}}))
    assert "log scaling needs min > 0" in _err(_with(parameters={
        "detach_offset_per_s": {"start": 0.3, "min": 0, "max": 1, "log": True}}))
    assert "NaN in a data point" in _err(_with(targets=[
        {"kind": "force_length", "points": [[1000, 0.5], [1100, None], [1160, 1]]}]))
    assert "NaN or infinite value" in _err(_with(targets=[
        {"kind": "force_velocity", "points": [[0, 1], [1, float("nan")], [2, 0.1]]}]))
    assert "2 data point(s); a target needs at least 3" in _err(_with(targets=[
        {"kind": "force_velocity", "points": [[0, 1], [1, 0.5]]}]))
    assert "kind='bogus'" in _err(_with(targets=[{"kind": "bogus"}]))
    assert "unknown key(s) colour" in _err(_with(colour=1))
    csv_path = tmp_path / "nan.csv"
    csv_path.write_text("t,f_act,cmd_length,force\n0.001,1,1160,5\n0.002,1,,6\n"
                        "0.003,1,1160,7\n")
    assert "NaN or empty cmd_length in data row 2" in _err(_with(targets=[
        {"kind": "timeseries", "csv": str(csv_path)}]))
    csv_path.write_text("t,f_act,force\n0.001,1,5\n")
    assert "lacks column(s) cmd_length" in _err(_with(targets=[
        {"kind": "timeseries", "csv": str(csv_path)}]))
    csv_path.write_bytes(b"t,f_act,cmd_length,force\n0.001,1,1160,5\xff\n")
    assert _err(_with(targets=[{"kind": "timeseries", "csv": str(csv_path)}])) \
        .endswith("nan.csv is not UTF-8 text")
    from xbridge_ros.fitting.targets import read_timeseries_csv
    csv_path.write_bytes(b"\xef\xbb\xbft,f_act,cmd_length,force\n0.001,1,1160,5\n")
    assert list(read_timeseries_csv(csv_path, "target")) == ["t", "f_act", "cmd_length",
                                                             "force"]  # a BOM is accepted
    with pytest.raises(FitError, match=r"fit spec .*missing\.yaml does not exist"):
        load_spec(tmp_path / "missing.yaml")


def test_recording_without_force_channel_and_in_force_mode(tmp_path) -> None:
    from mcap.writer import Writer

    from xbridge_ros.recording import (
        FLOAT64,
        encode_bool,
        encode_float64,
        encode_float64_multi_array,
        read_recording,
        schema_text,
    )
    from xbridge_ros.recording.scripted import record_scripted_run

    f_act, L = protocol_inputs()
    path = record_scripted_run(tmp_path / "run.mcap", np.column_stack([f_act, L])[:50],
                               dt_s=DT)
    rec = read_recording(path)
    enc = {FLOAT64: encode_float64, "std_msgs/msg/Bool": encode_bool,
           "std_msgs/msg/Float64MultiArray": encode_float64_multi_array}
    force_topic = next(t for t in rec.types if t.endswith("/force") or t == "force")
    out = tmp_path / "noforce.mcap"
    with open(out, "wb") as fp:
        w = Writer(fp)
        w.start(profile="ros2", library="test")
        for name, data in rec.metadata.items():
            if name != "rosbag2":
                w.add_metadata(name, data)
        for topic, msg_type in rec.types.items():
            if topic == force_topic:
                continue
            sid = w.register_schema(msg_type, "ros2msg", schema_text(msg_type).encode())
            ch = w.register_channel(topic, "cdr", sid)
            for t, v in rec.messages[topic]:
                w.add_message(ch, t, enc[msg_type](v), t)
        w.finish()
    d = _with(targets=[{"kind": "recording", "mcap": str(out)}])
    msg = _err(d)
    assert "has no channel" in msg and force_topic in msg
    d = _with(targets=[{"kind": "recording", "mcap": str(tmp_path / "absent.mcap")}])
    assert "absent.mcap" in _err(d)


def test_cli_errors_are_one_line_exit_2(tmp_path, capsys) -> None:
    spec_path = tmp_path / "s.yaml"
    spec_path.write_text(yaml.safe_dump(_with(parameters={
        "attach_rate_per_s": {"start": 50, "min": 100, "max": 400}})))
    rc = xbridge(["fit", str(spec_path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "exclude the start value 50" in err
    spec_path.write_text("name: [unclosed\n")
    rc = xbridge(["fit", str(spec_path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "not valid YAML" in err


def test_unreachable_scheduler_is_one_clear_error(tmp_path, capsys) -> None:
    from xbridge_ros.fitting.distributed import DaskEvaluator

    spec = spec_from_dict(GOOD)
    with pytest.raises(FitError, match=r"scheduler at tcp://127.0.0.1:9 does not answer "
                                       r"within 0.5 s"):
        DaskEvaluator(Objective(spec), scheduler="tcp://127.0.0.1:9", timeout_s=0.5)


def test_dt_check_penalises_step_size_dependence() -> None:
    fast = {"preset": "thesis", "max_rate_per_s": 20000, "attach_rate_per_s": 485.0,
            "attach_width_factor": 0.85, "detach_neg_coeff_per_s_nm3": 0.18,
            "detach_neg_x_nm": -5.4, "detach_pos_coeff_per_s_nm3": 0.15,
            "detach_pos_x_nm": -2.4}
    d = _with(dt_s=1e-4, base=fast,
              parameters={"detach_base_per_s": {"start": 255, "min": 10, "max": 1000},
                          "x_ps_nm": {"start": 9, "min": 2, "max": 12}},
              targets=[{"kind": "force_velocity", "name": "fv", "source": "degroote_fregly",
                        "velocities_L0_per_s": [0, 2, 5, 10], "max_ramp_s": 0.03,
                        "settle_s": 0.03}],
              dt_check={"dt_s": 1e-5, "tolerance": 0.01})
    spec = spec_from_dict(d)
    obj = Objective(spec)
    assert obj.n_residuals == 8
    z = spec.start_internal
    diffs = obj.dt_differences(z)["fv"]
    R = obj.residuals_chunk(z[None, :])[0]
    # sqrt(1 / 4) * (|diff| - tolerance)+ / tolerance, with the sign of diff
    want = 0.5 * np.sign(diffs) * np.maximum(0.0, np.abs(diffs) - 0.01) / 0.01
    assert np.allclose(R[4:], want)
    assert np.max(np.abs(diffs)) > 0.011  # the check sees the dt dependence
    assert np.count_nonzero(R[4:]) >= 1 and R[4] == 0.0  # within tolerance costs nothing
    assert "below the spec's dt_s" in _err(_with(dt_check={"dt_s": 1e-2}))
    assert "not a force_length or force_velocity target" in _err(_with(
        dt_check={"dt_s": 1e-4, "targets": ["nope"]}))


def test_invalid_parameter_sets_are_penalised_not_run() -> None:
    from xbridge_ros.fitting.objective import PENALTY

    spec = spec_from_dict(_with(parameters={
        "detach_neg_x_nm": {"start": -6, "min": -10, "max": 0},
        "detach_pos_x_nm": {"start": -3, "min": -10, "max": 0}}))
    R = Objective(spec).residuals_chunk(np.array([[-6.0, -3.0], [-2.0, -8.0]]))
    assert np.all(R[1] == PENALTY) and np.all(np.abs(R[0]) < 1)
    assert math.isfinite(float(R[0].sum()))


def test_experiment_sweep_cli(tmp_path, capsys) -> None:
    rc = xbridge(["experiment", "small_steps", "--quick", "--out", str(tmp_path),
                  "--no-progress", "--sweep", "k_cb_N_per_m=0.001,0.002"])
    out = capsys.readouterr().out
    assert rc == 0 and "2 point(s), in-process" in out
    data = json.loads((tmp_path / "small_steps_sweep.json").read_text())
    drops = [p["summary"]["force_drop_per_nm_N_per_m2"] for p in data["points"]]
    assert drops[1] == pytest.approx(2 * drops[0], rel=0.03)  # stiffness doubles with k_cb
    for bad, msg in ((["--sweep", "nope=1"], "'nope' is not a numeric parameter"),
                     (["--sweep", "x_ps_nm=linspace(1,2)"], "expected NAME=V1,V2"),
                     (["--sweep", "k_cb_N_per_m=-1"], "k_cb_N_per_m=-1.0 must be > 0"),
                     (["--dask", "2"], "give --sweep")):
        rc = xbridge(["experiment", "small_steps", "--quick", "--out", str(tmp_path), *bad])
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and msg in err, err
