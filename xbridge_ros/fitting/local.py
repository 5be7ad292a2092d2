"""Local stage: ``scipy.optimize.least_squares`` with bounds and a robust loss.

The Jacobian is by forward differences in the optimiser's coordinates, all of its columns
in one batch (the point and its n perturbations are one population). The parameter
uncertainty is the Gauss-Newton covariance at the solution, s^2 (J^T J)^-1 with
s^2 = sum(r^2) / (m - n), reported as one standard deviation in the parameter's own unit
(for a log-scaled parameter, p ln(10) sd(log10 p)), with a pseudo-inverse where J^T J is
singular: parameters the data do not determine (a share in a direction of J without a
singular value) get an infinite uncertainty, the others a finite one (see
:func:`uncertainty`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .spec import FitSpec


@dataclass
class LocalResult:
    """Outcome of the local stage (internal coordinates)."""

    z: np.ndarray
    cost: float
    converged: bool
    message: str
    evaluations: int
    residuals: np.ndarray
    jacobian: np.ndarray
    sd_internal: np.ndarray
    sd: np.ndarray
    correlation: np.ndarray
    wall_s: float


def _fd_points(z: np.ndarray, lower: np.ndarray, upper: np.ndarray,
               rel: float) -> tuple[np.ndarray, np.ndarray]:
    h = rel * np.maximum(1.0, np.abs(z))
    h = np.where(z + h > upper, -h, h)  # step inwards at an upper bound
    Z = np.repeat(z[None, :], z.size, axis=0)
    Z[np.arange(z.size), np.arange(z.size)] += h
    return Z, h


def uncertainty(spec: FitSpec, z: np.ndarray, J: np.ndarray,
                r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sd in internal coordinates, sd in own units, correlation matrix).

    The covariance is s^2 V diag(1/w^2) V^T over the singular values w of J above 1e-8
    of the largest (a pseudo-inverse of J^T J); a parameter with a share above 1e-3 in
    a dropped direction (the data do not determine it, e.g. a rate of a strain range no
    head reaches) gets an infinite sd, and its correlations are NaN.
    """
    m, n = J.shape
    dof = max(1, m - n)
    s2 = float(np.sum(r ** 2)) / dof
    try:
        _, w, Vt = np.linalg.svd(J, full_matrices=False)
    except np.linalg.LinAlgError:
        w, Vt = np.zeros(n), np.eye(n)
    keep = w > 1e-8 * (w[0] if w.size and w[0] > 0 else 1.0)
    V = Vt.T
    cov = (V[:, keep] / w[keep] ** 2) @ V[:, keep].T * s2
    undetermined = np.any(np.abs(V[:, ~keep]) > 1e-3, axis=1) if np.any(~keep) \
        else np.zeros(n, dtype=bool)
    sd_i = np.sqrt(np.maximum(np.diag(cov), 0.0))
    sd_i[undetermined] = math.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(sd_i, sd_i)
    corr[undetermined, :] = math.nan
    corr[:, undetermined] = math.nan
    vals = np.array([p.from_internal(zi) for p, zi in zip(spec.parameters, z)])
    scale = np.array([v * math.log(10.0) if p.log else 1.0
                      for p, v in zip(spec.parameters, vals)])
    return sd_i, sd_i * np.abs(scale), corr


def run_local(spec: FitSpec, evaluate: Callable[[np.ndarray], np.ndarray], z0: np.ndarray,
              progress: Callable[[str], None] | None = None) -> LocalResult:
    """least_squares of ``spec`` from internal point z0 with ``evaluate`` (rows -> residuals)."""
    opt = spec.local_options
    lo = np.array([b[0] for b in spec.internal_bounds])
    hi = np.array([b[1] for b in spec.internal_bounds])
    z0 = np.clip(np.asarray(z0, dtype=float), lo, hi)
    cache: dict[bytes, np.ndarray] = {}
    count = {"evals": 0, "iter": 0}
    t0 = time.perf_counter()

    def fun(z: np.ndarray) -> np.ndarray:
        key = np.asarray(z, dtype=float).tobytes()
        if key not in cache:
            count["evals"] += 1
            cache[key] = evaluate(np.asarray(z, dtype=float)[None, :])[0]
        return cache[key]

    def jac(z: np.ndarray) -> np.ndarray:
        z = np.asarray(z, dtype=float)
        Z, h = _fd_points(z, lo, hi, opt.fd_step)
        R = evaluate(Z)
        count["evals"] += Z.shape[0]
        count["iter"] += 1
        r0 = fun(z)
        if progress is not None:
            progress(f"local: iteration {count['iter']}, cost {0.5 * float(r0 @ r0):.6g}, "
                     f"{count['evals']} parameter sets, {time.perf_counter() - t0:.1f} s")
        return ((R - r0[None, :]) / h[:, None]).T

    res = least_squares(fun, z0, jac=jac, bounds=(lo, hi), loss=opt.loss,
                        f_scale=opt.f_scale, max_nfev=opt.max_nfev, x_scale="jac")
    r = fun(res.x)
    J = jac(res.x)
    sd_i, sd, corr = uncertainty(spec, res.x, J, r)
    return LocalResult(z=np.asarray(res.x, dtype=float), cost=0.5 * float(r @ r),
                       converged=bool(res.status > 0), message=str(res.message),
                       evaluations=count["evals"], residuals=r, jacobian=J,
                       sd_internal=sd_i, sd=sd, correlation=corr,
                       wall_s=time.perf_counter() - t0)
