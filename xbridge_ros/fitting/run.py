"""The fit as a whole: global stage, local stage, outputs (the API behind ``xbridge fit``).

:func:`fit` runs the stages the spec enables (differential evolution, then
least_squares from its best point), writes the params YAML, the report JSON and the PNG
(:mod:`xbridge_ros.fitting.report`) and returns the report. A stage that stops before its
convergence test is met (iteration or evaluation limit) makes ``converged`` false, says so
in ``message`` and on the progress stream, and the best point found is still written.
"""

from __future__ import annotations

import math
import platform
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from .global_ import run_global
from .local import run_local
from .objective import LocalEvaluator, Objective
from .report import ProgressPrinter, plot_fit, write_params_yaml, write_report_json
from .spec import FitSpec


def _target_report(spec: FitSpec, obj: Objective, z: np.ndarray) -> dict[str, Any]:
    R = obj.residuals_chunk(z[None, :])[0]
    model = obj.model_values(z)
    out: dict[str, Any] = {}
    for t, rs, m in zip(spec.targets, obj.layout.residual_slices, model):
        err = m - t.data
        out[t.name] = {
            "kind": t.kind, "weight": t.weight, "scale": t.scale, "points": t.n_points,
            "x": t.x if t.n_points <= 200 else None, "data": t.data if t.n_points <= 200
            else None, "model": m if t.n_points <= 200 else None,
            "rms_error": float(np.sqrt(np.mean(err ** 2))),
            "max_abs_error": float(np.max(np.abs(err))),
            "cost": 0.5 * float(np.sum(R[rs] ** 2)),
        }
    diffs = obj.dt_differences(z)
    if diffs:
        out["_dt_check"] = {
            "dt_s": spec.dt_check.dt_s, "tolerance": spec.dt_check.tolerance,
            "max_abs_difference": {k: float(np.max(np.abs(v))) for k, v in diffs.items()},
            "cost": 0.5 * float(np.sum(R[obj.layout.n_residuals:] ** 2))}
    return out


def fit(spec: FitSpec, out_dir: str | Path, seed: int | None = None,
        evaluator: Any = None, progress: ProgressPrinter | None = None,
        command: list[str] | None = None) -> dict[str, Any]:
    """Fit ``spec``; write ``NAME_params.yaml``, ``NAME_report.json``, ``NAME_fit.png``.

    Args:
        spec: from :func:`xbridge_ros.fitting.spec.load_spec`.
        out_dir: output directory (created).
        seed: the global stage's seed (default the spec's ``seed``).
        evaluator: rows of internal points -> residuals; default in process
            (:class:`~xbridge_ros.fitting.objective.LocalEvaluator`); a
            :class:`~xbridge_ros.fitting.distributed.DaskEvaluator` runs the batches on a
            cluster with the same results.
        progress: progress lines (default: stderr every 2 s).
        command: the command line to record in the report.
    """
    t0 = time.perf_counter()
    seed = spec.seed if seed is None else int(seed)
    progress = progress or ProgressPrinter()
    obj = evaluator.objective if evaluator is not None else Objective(spec)
    evaluate = evaluator or LocalEvaluator(obj)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    progress(f"fit {spec.name}: {len(spec.parameters)} parameter(s), {len(spec.targets)} "
             f"target(s), {obj.n_residuals} residuals, {obj.cell_steps_per_set} "
             f"half-sarcomere steps per parameter set, evaluator "
             f"{getattr(evaluate, 'description', 'custom')}", force=True)
    z = spec.start_internal
    stages: dict[str, Any] = {}
    converged = True
    messages = []
    start_cost = 0.5 * float(np.sum(evaluate(z[None, :])[0] ** 2))
    if spec.global_options.enabled:
        g = run_global(spec, evaluate, seed, progress)
        stages["global"] = {"cost": g.cost, "converged": g.converged, "message": g.message,
                            "generations": g.generations, "evaluations": g.evaluations,
                            "wall_s": g.wall_s, "values": spec.values(g.z)}
        progress(f"global: {'converged' if g.converged else 'NOT converged'} after "
                 f"{g.generations} generation(s), cost {g.cost:.6g} ({g.message})", force=True)
        converged &= g.converged
        if not g.converged:
            messages.append(f"global stage did not converge: {g.message}")
        if g.cost < start_cost:
            z = g.z
    sd = np.full(len(spec.parameters), math.nan)
    corr = None
    if spec.local_options.enabled:
        loc = run_local(spec, evaluate, z, progress)
        stages["local"] = {"cost": loc.cost, "converged": loc.converged,
                           "message": loc.message, "evaluations": loc.evaluations,
                           "wall_s": loc.wall_s}
        progress(f"local: {'converged' if loc.converged else 'NOT converged'}, cost "
                 f"{loc.cost:.6g} ({loc.message})", force=True)
        converged &= loc.converged
        if not loc.converged:
            messages.append(f"local stage did not converge: {loc.message}")
        z, sd, corr = loc.z, loc.sd, loc.correlation
    params = spec.params_at(z)
    values = spec.values(z)
    final = evaluate(z[None, :])[0]
    cost = 0.5 * float(final @ final)
    at_bound = [p.name for p, zi in zip(spec.parameters, z)
                if min(abs(zi - p.internal_bounds[0]), abs(zi - p.internal_bounds[1]))
                <= 1e-6 * max(1.0, abs(zi))]
    wall = time.perf_counter() - t0
    cmd = " ".join(shlex.quote(c) for c in command) if command else None
    desc = (f"fitted by xbridge fit ({spec.name}, {spec.source}), seed {seed}, cost {cost:.6g}"
            f"{'' if converged else ', NOT CONVERGED'}")
    params = params.replace(description=desc)
    report = {
        "name": spec.name, "spec": spec.source, "seed": seed, "command": cmd,
        "converged": converged, "message": "; ".join(messages) or "converged",
        "cost": cost, "start_cost": start_cost,
        "parameters": {p.name: {"value": values[p.name], "start": p.start, "min": p.lower,
                                "max": p.upper, "log": p.log, "sd": float(s),
                                "at_bound": p.name in at_bound}
                       for p, s in zip(spec.parameters, sd)},
        "correlation": corr, "targets": _target_report(spec, obj, z), "stages": stages,
        "dt_s": spec.dt_s, "wall_s": wall, "evaluator": getattr(evaluate, "description", ""),
        "parameter_sets_evaluated": obj.n_evaluations,
        "versions": {"xbridge_ros": __version__, "python": platform.python_version(),
                     "numpy": np.__version__},
    }
    paths = {"params": out / f"{spec.name}_params.yaml",
             "report": out / f"{spec.name}_report.json", "plot": out / f"{spec.name}_fit.png"}
    header = desc + (f"\ncommand: {cmd}" if cmd else "")
    write_params_yaml(paths["params"], params, header)
    write_report_json(paths["report"], report)
    plot_fit(paths["plot"], list(spec.targets), obj.model_values(z),
             f"{spec.name}: cost {cost:.4g}{'' if converged else ' (not converged)'}")
    report["files"] = {k: str(v) for k, v in paths.items()}
    state = "converged" if converged else "NOT CONVERGED (best point written)"
    progress(f"fit {spec.name}: {state}, cost {cost:.6g}, {wall:.1f} s; wrote "
             f"{paths['params']}", force=True)
    return report


def main_command() -> list[str]:
    """This process's command line (for the report)."""
    return [Path(sys.argv[0]).name, *sys.argv[1:]]
