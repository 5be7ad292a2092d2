"""The registry of experiments and :func:`run_benchmark`, the one entry point.

An experiment module has ``run(model, quick=False, elastic_tendon=False) -> dict`` returning
``{"tendon", "scores": {name: {"value", "split", "better", "unit", "what", ...}}, ...}``;
keys starting with ``_`` hold arrays for the figures and stay out of the JSON summary.
"""

from __future__ import annotations

import importlib
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .errors import BenchmarkError
from .models import CrossBridgeModel, MuscleModel, model_names, resolve_model

#: name -> (module, one-line description)
EXPERIMENTS: dict[str, tuple[str, str]] = {
    "kirsch1994": ("kirsch", "Kirsch, Boskov & Rymer 1994: stiffness and damping under "
                             "band-limited noise (9 cells x force levels)"),
    "herzog_leonard2002": ("herzog_leonard", "Herzog & Leonard 2002: active lengthening "
                                             "ramps at 3, 9, 27 mm/s, residual and passive "
                                             "force enhancement"),
    "force_velocity": ("force_velocity", "Herzog & Leonard 1997: isokinetic 4 mm ramps, "
                                         "shortening and lengthening (guard)"),
    "force_length": ("force_length", "isometric force-length, active and passive, against "
                                     "the soleus's isometric and passive data (guard)"),
    "short_range_stiffness": ("short_range", "Campbell & Moss 2000: short-range stiffness, "
                                             "its loss on a second stretch and recovery "
                                             "with rest"),
    "leonard2010": ("leonard2010", "Leonard, Joumaa & Herzog 2010: active stretch far "
                                   "beyond filament overlap (validation)"),
}


def list_experiments() -> list[tuple[str, str]]:
    """(name, description) of every experiment, in run order."""
    return [(k, v[1]) for k, v in EXPERIMENTS.items()]


def check_experiments(names: list[str] | None) -> list[str]:
    """The experiments to run (all when names is empty); BenchmarkError for an unknown one."""
    if not names:
        return list(EXPERIMENTS)
    for n in names:
        if n not in EXPERIMENTS:
            raise BenchmarkError(f"unknown experiment {n!r}; choose from "
                                 f"{', '.join(EXPERIMENTS)}")
    return list(dict.fromkeys(names))


def run_experiment(name: str, model: MuscleModel, quick: bool = False,
                   elastic_tendon: bool = False) -> dict:
    """One experiment for one model, with its wall time and the cost of its model steps."""
    module = importlib.import_module(f".{EXPERIMENTS[name][0]}", __package__)
    before = (model.cost.steps, model.cost.simulated_s, model.cost.wall_s)
    t0 = time.perf_counter()
    if elastic_tendon and not model.elastic_tendon_ok:
        result = module.run(model, quick=quick, elastic_tendon=False)
        result["note"] = f"{model.name} has no tendon compliance: rigid tendon"
    else:
        result = module.run(model, quick=quick, elastic_tendon=elastic_tendon)
    wall = time.perf_counter() - t0
    steps = model.cost.steps - before[0]
    sim = model.cost.simulated_s - before[1]
    mw = model.cost.wall_s - before[2]
    result["cost"] = {"wall_s": wall, "model_steps": steps, "simulated_s": sim,
                      "model_wall_s": mw, "steps_per_s": steps / mw if mw > 0 else None,
                      "wall_s_per_simulated_s": mw / sim if sim > 0 else None}
    return result


def warm_up() -> float:
    """Import what the experiments use (scipy's signal, interpolate and optimize; the
    model's compiled kernels) before anything is timed; returns its wall time, s."""
    t0 = time.perf_counter()
    import scipy.interpolate  # noqa: F401
    import scipy.optimize  # noqa: F401
    import scipy.signal  # noqa: F401

    from ..core.model import resolve_backend

    resolve_backend("auto")
    return time.perf_counter() - t0


def _task(exp: str, model_arg: str, key: str, quick: bool, elastic: bool
          ) -> tuple[dict, dict]:
    warm_up()
    model = resolve_model(model_arg)
    model.name = key
    return run_experiment(exp, model, quick, elastic), model.describe()


def run_benchmark(experiments: list[str] | None, models: list[str], out_dir: str | Path | None
                  = None, quick: bool = False, elastic_tendon: bool = False,
                  progress: Callable[[str], None] | None = None,
                  client: Any = None, figures: bool = True) -> dict:
    """Run experiments x models; write DIR/benchmark_summary.json, DIR/benchmark.md and the
    figures when out_dir is given. ``client``: a dask.distributed Client to spread the
    (experiment, model) pairs over. Returns the summary (with the figure arrays under
    keys starting with ``_``)."""
    exps = check_experiments(experiments)
    if not models:
        raise BenchmarkError("no --model given")
    resolved: dict[str, MuscleModel] = {}
    for arg in dict.fromkeys(models):  # resolve all first: a bad one fails early, one line
        model = resolve_model(arg)
        key = model.name if model.name not in resolved else arg  # a params file: its stem
        model.name = key
        resolved[key] = model
    summary: dict = {
        "benchmark": "xbridge benchmark", "quick": bool(quick),
        "tendon": "elastic" if elastic_tendon else "rigid",
        "machine": {"cpus": os.cpu_count(), "load_average_start": list(os.getloadavg())},
        "models": {}, "experiments": {}}
    summary["startup_s"] = warm_up()  # imports and kernel load: not any model's cost
    t0 = time.perf_counter()
    pairs = [(e, m) for e in exps for m in resolved]
    if client is not None:
        args = {key: (m.params_source if isinstance(m, CrossBridgeModel) else key)
                for key, m in resolved.items()}
        futures = {pair: client.submit(_task, pair[0], args[pair[1]], pair[1], quick,
                                       elastic_tendon, pure=False) for pair in pairs}
        results = {}
        for pair, fut in futures.items():
            results[pair], desc = fut.result()
            summary["models"].setdefault(pair[1], desc)
            if progress:
                progress(f"{pair[0]} {pair[1]}: {results[pair]['cost']['wall_s']:.1f} s")
    else:
        results = {}
        for e, m in pairs:
            results[(e, m)] = run_experiment(e, resolved[m], quick, elastic_tendon)
            if progress:
                progress(f"{e} {m}: {results[(e, m)]['cost']['wall_s']:.1f} s")
        for m, model in resolved.items():
            summary["models"][m] = model.describe()
    for e in exps:
        summary["experiments"][e] = {"description": EXPERIMENTS[e][1],
                                     "models": {m: results[(e, m)] for m in resolved}}
    for m in resolved:
        cs = [results[(e, m)]["cost"] for e in exps]
        steps = sum(c["model_steps"] for c in cs)
        mw = sum(c["model_wall_s"] for c in cs)
        sim = sum(c["simulated_s"] for c in cs)
        summary["models"][m]["cost"] = {
            "wall_s": sum(c["wall_s"] for c in cs), "model_steps": steps,
            "simulated_s": sim, "steps_per_s": steps / mw if mw > 0 else None,
            "wall_s_per_simulated_s": mw / sim if sim > 0 else None}
    summary["wall_s"] = time.perf_counter() - t0
    summary["machine"]["load_average_end"] = list(os.getloadavg())
    if out_dir is not None:
        from .report import write_report

        summary["files"] = write_report(summary, Path(out_dir), figures=figures)
    return summary


__all__ = ["EXPERIMENTS", "check_experiments", "list_experiments", "model_names",
           "resolve_model", "run_benchmark", "run_experiment"]
