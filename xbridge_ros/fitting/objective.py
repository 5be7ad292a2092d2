"""Residuals of a fit spec for a whole population of parameter sets, as one batch.

:class:`Objective` lays the cells of every target side by side (one parameter set
needs ``n_cells`` cells), repeats them for every parameter set of a population, and runs
them as ONE :class:`~xbridge_ros.core.model.HalfSarcomereBatch` (a batch takes a
sequence of parameter sets, one per cell). A population larger than ``chunk_size`` sets
runs as several such batches (chunks); the in-process and the Dask evaluators use the same
chunks, and each cell's result does not depend on the other cells of its batch, so both
give the same floats.

A parameter set that is not valid (a bound combination the model rejects, rates that
are not finite / not positive, or attachment so fast that one step of dt_s could overfill
the available sites, which the batch refuses) gets residuals of :data:`PENALTY` instead
of a run, and so does any non-finite residual (e.g. an isometric reference force of zero).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.model import HalfSarcomereBatch, ModelInputError
from ..core.params import HalfSarcomereParams, ParameterError
from ..core.rates import rates_per_s
from .spec import FitSpec

#: The residual given to every point of an invalid parameter set.
PENALTY = 1e3
#: Steps run per HalfSarcomereBatch.run call (bounds the memory of its outputs).
TIME_CHUNK = 500


@dataclass
class Layout:
    """Where each target's cells and residuals sit."""

    cell_slices: tuple[slice, ...]
    residual_slices: tuple[slice, ...]
    row_offsets: tuple[int, ...]
    """First row of each target's own protocol in the common time axis."""
    n_steps: int
    n_cells: int
    n_residuals: int


class Objective:
    """Residuals of ``spec`` at internal points (rows of Z); see the module docstring."""

    def __init__(self, spec: FitSpec, backend: str = "auto") -> None:
        self.spec = spec
        self.backend = backend
        protos = [t.protocol(spec.dt_s, spec.base) for t in spec.targets]
        T = max(p.n_steps for p in protos)
        fa, cmd, L0, cells, res, offs = [], [], [], [], [], []
        c = r = 0
        for t, p in zip(spec.targets, protos):
            a, b = p.padded(T)
            fa.append(a)
            cmd.append(b)
            L0.append(p.initial_length_nm)
            cells.append(slice(c, c + p.n_cells))
            res.append(slice(r, r + t.n_points))
            offs.append(T - p.n_steps)
            c += p.n_cells
            r += t.n_points
        self.f_act = np.concatenate(fa, axis=1)
        self.cmd_length_nm = np.concatenate(cmd, axis=1)
        self.initial_length_nm = np.concatenate(L0)
        self.layout = Layout(tuple(cells), tuple(res), tuple(offs), T, c, r)
        self.n_evaluations = 0
        self.fine: Objective | None = None
        self._fine_index: tuple[int, ...] = ()
        if spec.dt_check is not None:
            chk = spec.dt_check
            sub = dataclasses.replace(
                spec, dt_s=chk.dt_s, dt_check=None,
                targets=tuple(t for t in spec.targets if t.name in chk.targets))
            self.fine = Objective(sub, backend)
            names = [t.name for t in spec.targets]
            self._fine_index = tuple(names.index(t.name) for t in sub.targets)

    # -------------------------------------------------------------- helpers
    @property
    def n_residuals(self) -> int:
        """Residuals per parameter set (the targets', then the dt check's)."""
        return self.layout.n_residuals + (self.fine.layout.n_residuals if self.fine else 0)

    @property
    def cell_steps_per_set(self) -> int:
        """Half-sarcomere steps one parameter set costs (with the dt check's)."""
        own = self.layout.n_steps * self.layout.n_cells
        return own + (self.fine.cell_steps_per_set if self.fine else 0)

    def params_of(self, z: np.ndarray) -> HalfSarcomereParams | None:
        """The parameter set at internal point z, or None if the model rejects it."""
        try:
            p = self.spec.params_at(np.asarray(z, dtype=float))
            f, g = rates_per_s(p)
        except ParameterError:
            return None
        # the batch refuses a dt at which one step's attachment could overfill the sites
        dt = self.spec.dt_s
        if float(np.sum(f / g * -np.expm1(-g * dt))) > 1.0:
            return None
        return p

    def forces(self, params: Sequence[HalfSarcomereParams]) -> np.ndarray:
        """Total force (T, P, n_cells) of the cells of ``params`` (one batch run)."""
        P, C = len(params), self.layout.n_cells
        cells = [p for p in params for _ in range(C)]
        batch = HalfSarcomereBatch(cells, initial_length_nm=np.tile(self.initial_length_nm, P),
                                   backend=self.backend)
        T = self.layout.n_steps
        force = np.empty((T, P * C))
        fa = np.tile(self.f_act, (1, P))
        cmd = np.tile(self.cmd_length_nm, (1, P))
        for k in range(0, T, TIME_CHUNK):
            out = batch.run(self.spec.dt_s, fa[k:k + TIME_CHUNK], cmd[k:k + TIME_CHUNK])
            force[k:k + TIME_CHUNK] = out["force"]
        self.n_evaluations += P
        return force.reshape(T, P, C)

    def _target_residuals(self, force: np.ndarray, model: bool = False) -> np.ndarray:
        lay = self.layout
        P = force.shape[1]
        out = np.empty((P, lay.n_residuals))
        for t, cs, rs, off in zip(self.spec.targets, lay.cell_slices, lay.residual_slices,
                                  lay.row_offsets):
            f = force[off:, :, cs]
            with np.errstate(divide="ignore", invalid="ignore"):
                out[:, rs] = t.model_values(f) if model else t.residuals(f)
        return out

    # ------------------------------------------------------------ evaluation
    def residuals_chunk(self, Z: np.ndarray) -> np.ndarray:
        """Residuals (P, m) of the rows of Z (internal points), as one batch."""
        Z = np.atleast_2d(np.asarray(Z, dtype=float))
        out = np.full((Z.shape[0], self.n_residuals), PENALTY)
        params = [self.params_of(z) for z in Z]
        if self.fine is not None:  # the finer step may refuse what dt_s accepts
            params = [p if p is not None and self.fine.params_of(z) is not None else None
                      for p, z in zip(params, Z)]
        ok = [i for i, p in enumerate(params) if p is not None]
        if ok:
            try:
                out[ok] = self._residuals_of([params[i] for i in ok])
            except ModelInputError:
                for i in ok:  # find the set that fails; the others keep their values
                    try:
                        out[i] = self._residuals_of([params[i]])[0]
                    except ModelInputError:
                        pass
        out[~np.isfinite(out)] = PENALTY
        return out

    def _residuals_of(self, params: list[HalfSarcomereParams]) -> np.ndarray:
        force = self.forces(params)
        R = self._target_residuals(force)
        if self.fine is None:
            return R
        chk = self.spec.dt_check
        coarse = self._target_residuals(force, model=True)
        fine = self.fine._target_residuals(self.fine.forces(params), model=True)
        extra = []
        for j, k in enumerate(self._fine_index):
            rs, fs = self.layout.residual_slices[k], self.fine.layout.residual_slices[j]
            m = rs.stop - rs.start
            diff = coarse[:, rs] - fine[:, fs]
            over = np.maximum(0.0, np.abs(diff) - chk.tolerance) * np.sign(diff)
            extra.append(np.sqrt(chk.weight / m) * over / chk.tolerance)
        return np.concatenate([R, *extra], axis=1)

    def model_values(self, z: np.ndarray) -> list[np.ndarray]:
        """Each target's model values at one internal point (for reports and plots)."""
        p = self.params_of(z)
        if p is None:
            return [np.full(t.n_points, np.nan) for t in self.spec.targets]
        vals = self._target_residuals(self.forces([p]), model=True)[0]
        return [vals[rs] for rs in self.layout.residual_slices]

    def dt_differences(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """Value at the spec's dt minus value at the dt check's dt, per checked target."""
        if self.fine is None:
            return {}
        p = self.params_of(z)
        if p is None:
            return {}
        coarse = self.model_values(z)
        fine = self.fine.model_values(z)
        return {t.name: coarse[k] - fine[j]
                for j, (k, t) in enumerate(zip(self._fine_index, self.fine.spec.targets))}


def chunks(n: int, size: int) -> list[slice]:
    """Slices of 0..n in pieces of at most ``size`` (the unit of work of every evaluator)."""
    return [slice(i, min(n, i + size)) for i in range(0, n, size)]


def evaluate_chunk(objective: Objective, Z: np.ndarray) -> np.ndarray:
    """One unit of work: the residuals of a chunk of points (a Dask task runs this)."""
    return objective.residuals_chunk(Z)


class LocalEvaluator:
    """Evaluates a population in this process, chunk by chunk."""

    def __init__(self, objective: Objective, chunk_size: int | None = None) -> None:
        self.objective = objective
        self.chunk_size = chunk_size or objective.spec.global_options.chunk_size
        self.description = "in-process"

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        Z = np.atleast_2d(Z)
        return np.concatenate([evaluate_chunk(self.objective, Z[s])
                               for s in chunks(Z.shape[0], self.chunk_size)])

    def close(self) -> None:
        pass
