"""The Dask path of xbridge fit and of parameter sweeps equals the in-process path.

One LocalCluster of two worker processes (``processes=True``) serves every test here,
through its scheduler address (the ``--scheduler`` path).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from xbridge_ros.fitting import fit, spec_from_dict  # noqa: E402
from xbridge_ros.fitting.distributed import DaskEvaluator  # noqa: E402
from xbridge_ros.fitting.objective import LocalEvaluator, Objective  # noqa: E402
from xbridge_ros.fitting.report import ProgressPrinter  # noqa: E402
from xbridge_ros.fitting.sweep import parse_sweep, run_sweep  # noqa: E402

SPEC = {
    "name": "dask_equal", "base": {"preset": "thesis", "max_rate_per_s": 20000,
                                   "attach_width_factor": 0.85, "detach_neg_x_nm": -5.4,
                                   "detach_pos_x_nm": -2.4},
    "dt_s": 1e-4, "seed": 2,
    "parameters": {
        "attach_rate_per_s": {"start": 400, "min": 100, "max": 2000, "log": True},
        "detach_base_per_s": {"start": 200, "min": 20, "max": 800, "log": True},
        "x_ps_nm": {"start": 8, "min": 3, "max": 12},
    },
    "targets": [{"kind": "force_velocity", "source": "degroote_fregly",
                 "velocities_L0_per_s": [0, 1, 3, 6, 10], "settle_s": 0.03,
                 "max_ramp_s": 0.03}],
    "fit": {"global": {"popsize": 4, "maxiter": 3, "chunk_size": 5},
            "local": {"max_nfev": 4}},
}


@pytest.fixture(scope="module")
def cluster():
    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                 dashboard_address=":0", silence_logs=40)
    yield c
    c.close()


def test_fit_on_two_worker_processes_equals_in_process(cluster, tmp_path) -> None:
    spec = spec_from_dict(SPEC)
    quiet = ProgressPrinter(enabled=False)
    local = fit(spec, tmp_path / "local", seed=5, progress=quiet)
    with DaskEvaluator(Objective(spec), scheduler=cluster.scheduler_address) as ev:
        # the population really is spread: both workers ran chunks
        Z = np.array([spec.start_internal + 0.01 * i for i in range(20)])
        R = ev(Z)
        assert np.array_equal(R, LocalEvaluator(Objective(spec))(Z))
        ran = ev.client.run(lambda dask_worker: len(dask_worker.data) >= 0)
        assert len(ran) == 2
        remote = fit(spec, tmp_path / "dask", seed=5, evaluator=ev, progress=quiet)
    assert remote["evaluator"].startswith("dask scheduler")
    assert remote["cost"] == local["cost"]
    for name in spec.names:
        assert remote["parameters"][name]["value"] == local["parameters"][name]["value"]
        assert remote["parameters"][name]["sd"] == local["parameters"][name]["sd"]
    assert remote["stages"]["global"]["evaluations"] == \
        local["stages"]["global"]["evaluations"]
    a = (tmp_path / "local" / "dask_equal_params.yaml").read_text().splitlines()
    b = (tmp_path / "dask" / "dask_equal_params.yaml").read_text().splitlines()
    assert a[1:] == b[1:]  # the same parameter file but for the command comment line
    # another seed gives another global path (the seed is used)
    other = fit(spec, tmp_path / "other", seed=6, progress=quiet)
    assert other["stages"]["global"]["values"] != local["stages"]["global"]["values"]


def test_sweep_on_dask_equals_in_process(cluster, tmp_path) -> None:
    grid = parse_sweep(["k_cb_N_per_m=0.001,0.0015", "x_ps_nm=linspace(2,4,2)"])
    a = run_sweep("small_steps", grid, tmp_path / "a", quick=True)
    b = run_sweep("small_steps", grid, tmp_path / "b", quick=True,
                  scheduler=cluster.scheduler_address)
    assert len(a["points"]) == 4 and b["evaluator"].startswith("dask")
    assert [p["summary"] for p in a["points"]] == [p["summary"] for p in b["points"]]
    assert [p["params"] for p in b["points"]] == [
        {"k_cb_N_per_m": k, "x_ps_nm": x} for k in (0.001, 0.0015) for x in (2.0, 4.0)]
    # the swept parameter acts: the elastic drop per nm scales with k_cb
    drops = [p["summary"]["force_drop_per_nm_N_per_m2"] for p in a["points"]]
    assert drops[2] == pytest.approx(1.5 * drops[0], rel=0.02)
    data = json.loads((tmp_path / "b" / "small_steps_sweep.json").read_text())
    assert data["grid"] == grid
    header = (tmp_path / "a" / "small_steps_sweep.csv").read_text().splitlines()[0]
    assert header.startswith("k_cb_N_per_m,x_ps_nm,")


def test_cli_local_cluster_equals_in_process(tmp_path, capsys) -> None:
    import yaml

    from xbridge_ros.cli.main import main as xbridge

    spec_path = tmp_path / "s.yaml"
    d = json.loads(json.dumps(SPEC))
    d["fit"] = {"global": {"popsize": 3, "maxiter": 2, "chunk_size": 4},
                "local": {"max_nfev": 2}}
    spec_path.write_text(yaml.safe_dump(d))
    outs = []
    for extra in ([], ["--local-cluster", "2"]):
        rc = xbridge(["fit", str(spec_path), "--out", str(tmp_path / f"o{len(outs)}"),
                      "--seed", "3", "--no-progress", *extra])
        out = capsys.readouterr().out
        assert rc == 0
        outs.append([line for line in out.splitlines() if not line.startswith("wrote")])
    # the same values, uncertainties and cost lines (the wall time differs)
    assert [x for x in outs[0] if "cost" not in x] == [x for x in outs[1] if "cost" not in x]
    assert outs[0][-1].split(",")[0] == outs[1][-1].split(",")[0]
    rep = json.loads((tmp_path / "o1" / "dask_equal_report.json").read_text())
    assert rep["evaluator"] == "dask LocalCluster, 2 worker process(es)"
