"""``xbridge benchmark``: a --quick run of every experiment and model, the outputs, and
bad input as one line each."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from xbridge_ros.benchmark import data as bdata
from xbridge_ros.benchmark.run import EXPERIMENTS
from xbridge_ros.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
# the two-state fast preset (issue 24 refitted skeletal_fast with titin and the OFF state)
PARAMS = ROOT / "config" / "fits" / "skeletal_fast_2state_params.yaml"


def one_line_error(capsys, argv: list[str], match: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("xbridge benchmark: error: ") and match in err, err
    return err


def test_quick_run_of_every_experiment_and_model(tmp_path, capsys):
    out = tmp_path / "bench"
    models = ["thesis", "skeletal_fast_2state", "hill", "mujoco", str(PARAMS)]
    argv = ["benchmark", "--quick", "--out", str(out)]
    for m in models:
        argv += ["--model", m]
    assert main(argv) == 0
    summary = json.loads((out / "benchmark_summary.json").read_text())
    assert set(summary["experiments"]) == set(EXPERIMENTS)
    names = ["thesis", "skeletal_fast_2state", "hill", "mujoco", "skeletal_fast_2state_params"]
    assert list(summary["models"]) == names
    for exp, e in summary["experiments"].items():
        for m in names:
            scores = e["models"][m]["scores"]
            assert scores, (exp, m)
            assert {s["split"] for s in scores.values()} <= {"fit", "validation"}
            assert e["models"][m]["cost"]["model_steps"] > 0
    cells = summary["experiments"]["kirsch1994"]["models"]["skeletal_fast_2state"]["cells"]
    for key in ("amplitude_mm", "bandwidth_hz", "force_N", "K_N_per_mm", "B_N_s_per_mm",
                "vaf", "data_K_N_per_mm", "data_B_N_s_per_mm", "split"):
        assert all(key in c for c in cells)
    # the params file of the preset scores as the preset
    k = summary["experiments"]["kirsch1994"]["models"]
    assert k["skeletal_fast_2state_params"]["cells"][0]["K_N_per_mm"] == pytest.approx(
        k["skeletal_fast_2state"]["cells"][0]["K_N_per_mm"], rel=1e-6)
    # known results: no titin, no residual force enhancement; Hill no stiffness
    hl = summary["experiments"]["herzog_leonard2002"]["models"]
    for m in ("thesis", "skeletal_fast_2state", "hill", "mujoco"):
        assert abs(hl[m]["speeds"][0]["rfe_N"]) < 1.0
    md = (out / "benchmark.md").read_text()
    for exp in EXPERIMENTS:
        assert f"## {exp}" in md
    assert "| score | split | thesis | skeletal_fast_2state | hill | mujoco |" in md
    assert "**" in md
    for f in summary["files"].values():
        assert (out / f).is_file()
    for m in names:
        c = summary["models"][m]["cost"]
        assert c["steps_per_s"] > 0 and c["wall_s_per_simulated_s"] > 0


def test_list(capsys):
    assert main(["benchmark", "--list"]) == 0
    out = capsys.readouterr().out
    for exp in EXPERIMENTS:
        assert exp in out
    assert "hill" in out and "mujoco" in out and "skeletal_fast_2state" in out


def test_unknown_experiment(capsys, tmp_path):
    one_line_error(capsys, ["benchmark", "nosuch", "--model", "hill", "--out",
                            str(tmp_path)], "unknown experiment 'nosuch'")


def test_unknown_model(capsys, tmp_path):
    one_line_error(capsys, ["benchmark", "--model", "nosuch", "--out", str(tmp_path)],
                   "unknown model 'nosuch'")


def test_no_model(capsys, tmp_path):
    one_line_error(capsys, ["benchmark", "--out", str(tmp_path)], "--model")


@pytest.mark.parametrize("text,match", [
    ("a: [\n", "not valid YAML"),
    ("k_cb_N_per_m: -1\n", "k_cb_N_per_m"),
    ("no_such_parameter: 3\n", "does not load"),
])
def test_params_file_that_does_not_load(capsys, tmp_path, text, match):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    err = one_line_error(capsys, ["benchmark", "--model", str(p), "--out",
                                  str(tmp_path / "o")], match)
    assert "the params file does not load" in err


def test_missing_params_file(capsys, tmp_path):
    one_line_error(capsys, ["benchmark", "--model", str(tmp_path / "none.yaml"), "--out",
                            str(tmp_path)], "no such params file")


def test_data_table_missing_a_column(capsys, tmp_path, monkeypatch):
    data = tmp_path / "data"
    shutil.copytree(bdata.DATA_DIR, data)
    t = data / "kirsch1994_stiffness.csv"
    t.write_text(t.read_text().replace(",K_N_per_mm", ",K"))
    monkeypatch.setattr(bdata, "DATA_DIR", data)
    one_line_error(capsys, ["benchmark", "kirsch1994", "--quick", "--model", "hill",
                            "--out", str(tmp_path / "o"), "--no-figures"],
                   "data table kirsch1994_stiffness.csv: missing column 'K_N_per_mm'")


def test_a_scheduler_that_does_not_answer_is_one_line():
    pytest.importorskip("distributed")
    from xbridge_ros.benchmark import BenchmarkError
    from xbridge_ros.benchmark.distributed import connect

    with pytest.raises(BenchmarkError, match="does not answer") as exc:
        connect("tcp://127.0.0.1:9", timeout_s=0.5)
    assert "\n" not in str(exc.value)


class _Done:
    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


class _InlineClient:
    """A stand-in for a dask Client: runs each submitted task at once (the tasks must be
    self-contained: model resolved by name or file on the worker)."""

    def submit(self, fn, *args, pure=True):
        return _Done(fn(*args))


def test_spreading_over_a_client_gives_the_same_scores():
    from xbridge_ros.benchmark.run import run_benchmark

    models = ["hill", str(PARAMS)]
    a = run_benchmark(["force_length"], models, quick=True)
    b = run_benchmark(["force_length"], models, quick=True, client=_InlineClient())
    for m in ("hill", "skeletal_fast_2state_params"):
        sa = a["experiments"]["force_length"]["models"][m]["scores"]
        sb = b["experiments"]["force_length"]["models"][m]["scores"]
        assert {k: v["value"] for k, v in sa.items()} == {k: v["value"] for k, v in sb.items()}
    assert list(b["models"]) == ["hill", "skeletal_fast_2state_params"]
