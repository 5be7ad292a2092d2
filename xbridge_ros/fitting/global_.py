"""Global stage: ``scipy.optimize.differential_evolution`` over the bounded box.

The optimiser runs with ``vectorized=True`` (and therefore ``updating="deferred"``): each
generation's whole population reaches the evaluator at once and is run as batches (one
:class:`~xbridge_ros.core.model.HalfSarcomereBatch` per chunk, in process or on Dask).
The spec's start point is placed in the initial population (``x0``). With the same seed
the run is deterministic, whatever evaluator computes the population.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import differential_evolution

from .spec import FitSpec


@dataclass
class GlobalResult:
    """Outcome of the global stage (internal coordinates)."""

    z: np.ndarray
    cost: float
    converged: bool
    message: str
    generations: int
    evaluations: int
    wall_s: float


def cost_of(R: np.ndarray) -> np.ndarray:
    """0.5 * sum of squared residuals per row (the least-squares cost, linear loss)."""
    return 0.5 * np.sum(np.asarray(R) ** 2, axis=-1)


def run_global(spec: FitSpec, evaluate: Callable[[np.ndarray], np.ndarray], seed: int,
               progress: Callable[[str], None] | None = None) -> GlobalResult:
    """Differential evolution of ``spec`` with ``evaluate`` (rows of Z -> residuals)."""
    opt = spec.global_options
    counter = {"evals": 0, "gen": 0}
    t0 = time.perf_counter()

    def fun(X: np.ndarray) -> np.ndarray:  # X: (n_params, S), as scipy passes it
        Z = np.atleast_2d(np.asarray(X, dtype=float).T)
        counter["evals"] += Z.shape[0]
        return cost_of(evaluate(Z))

    def callback(intermediate_result) -> None:
        counter["gen"] += 1
        if progress is not None:
            progress(f"global: generation {counter['gen']}/{opt.maxiter}, best cost "
                     f"{float(intermediate_result.fun):.6g}, {counter['evals']} parameter "
                     f"sets, {time.perf_counter() - t0:.1f} s")

    res = differential_evolution(
        fun, bounds=spec.internal_bounds, strategy="best1bin", maxiter=opt.maxiter,
        popsize=opt.popsize, tol=opt.tol, mutation=opt.mutation,
        recombination=opt.recombination, rng=np.random.default_rng(seed), callback=callback,
        polish=False, init=opt.init, updating="deferred", vectorized=True,
        x0=spec.start_internal)
    return GlobalResult(z=np.asarray(res.x, dtype=float), cost=float(res.fun),
                        converged=bool(res.success), message=str(res.message),
                        generations=int(res.nit), evaluations=counter["evals"],
                        wall_s=time.perf_counter() - t0)
