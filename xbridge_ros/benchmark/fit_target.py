"""Benchmark experiments as fit targets (``xbridge fit``'s ``kind: benchmark``).

The fitting layer runs every target as half-sarcomere cells in length control at the
spec's dt (one HalfSarcomereBatch for a whole population). A benchmark experiment with a
rigid tendon is exactly that: the soleus's path change maps to the half-sarcomere command
L0 (l_f0 + x / (l_opt cos alpha)) (L0: the base set's optimal length), and its force is the
cells' stress times F0 cos(alpha) / sigma_ref, sigma_ref the stress of one reference cell
held isometric at L0 and full activation (so every set has the soleus's F0, as in
:mod:`.models`). The cross-bridge model's isometric force is proportional to activation,
so a Kirsch cell at force level F runs at activation F / (F0 cos alpha).

Supported:

* ``kirsch1994``: ``cells: fit`` (0.8 mm, 35 Hz at 2.5, 5, 8, 11.5 N), ``all``, or a list
  of ``[amplitude_mm, bandwidth_hz, force_N]``. Two points per cell: log(K / K_data) and
  log(B / B_data), the data lines read at the cell's mean force (a cell without a data
  line, 0.8 mm 90 Hz for K, is refused).
* ``herzog_leonard2002``: ``cells: fit`` (9 mm/s), ``all`` or a list of speeds (mm/s):
  the model's force minus the data at every data sample of the six trials, in F0.

Validation cells (BENCHMARKS.md) are refused with one line unless ``allow_validation``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import herzog_leonard, kirsch
from .errors import BenchmarkError
from .identification import identify
from .muscle import CAT_SOLEUS
from .protocols import Protocol

SUPPORTED = ("kirsch1994", "herzog_leonard2002")


@dataclass
class BenchmarkCells:
    """The cells and the residual points of one benchmark fit target."""

    experiment: str
    selection: list
    protocols: list[Protocol]
    labels: list[str]

    @property
    def n_points(self) -> int:
        return len(self.labels)

    def protocol(self, dt_s: float, L0_nm: float) -> tuple[np.ndarray, np.ndarray,
                                                           np.ndarray]:
        """(f_act, cmd_length_nm) of shape (T, n) and the start lengths (n,): the trials
        (settle included) then the reference cell; shorter trials rest first."""
        m = CAT_SOLEUS
        per = 1.0 / (m.optimal_fiber_length_m * m.cos_alpha)
        n_s = [int(round(p.settle_s / dt_s)) for p in self.protocols]
        n_t = [int(round(p.duration_s / dt_s)) + 1 for p in self.protocols]
        T = max(a + b for a, b in zip(n_s, n_t))
        n = len(self.protocols) + 1
        fa = np.zeros((T, n))
        cmd = np.empty((T, n))
        for j, (p, a, b) in enumerate(zip(self.protocols, n_s, n_t)):
            t = (np.arange(-a, b) + 1) * dt_s
            pad = T - (a + b)
            L = L0_nm * (p.fiber_length_norm0 + p.path_m(t) * per)
            cmd[:, j] = np.concatenate([np.full(pad, L[0]), L])
            fa[pad:, j] = np.clip(p.activation(t, dt_s), 0.0, 1.0)
        fa[:, -1] = 1.0
        cmd[:, -1] = L0_nm
        return fa, cmd, cmd[0].copy()

    def _traces(self, force: np.ndarray, dt_s: float) -> tuple[list, np.ndarray]:
        """[(t, F_N (P, T_j))] per trial from the cells' stress (T, P, n)."""
        m = CAT_SOLEUS
        sigma_ref = force[-1, :, -1]
        scale = m.max_isometric_force_N * m.cos_alpha / sigma_ref  # (P,)
        T = force.shape[0]
        out = []
        for j, p in enumerate(self.protocols):
            nt = int(round(p.duration_s / dt_s)) + 1
            t = np.arange(nt) * dt_s + dt_s
            out.append((t, force[T - nt:, :, j].T * scale[:, None]))
        return out, scale

    def values(self, force: np.ndarray, dt_s: float) -> np.ndarray:
        """(P, n_points) residual values (their data are 0) from the stress (T, P, n)."""
        traces, _ = self._traces(force, dt_s)
        P = force.shape[1]
        if self.experiment == "kirsch1994":
            lines = kirsch.data_lines()
            out = np.empty((P, 2 * len(self.protocols)))
            for j, (p, (t, F)) in enumerate(zip(self.protocols, traces)):
                A, bw = p.meta["amplitude_mm"], p.meta["bandwidth_hz"]
                ta = np.arange(0.0, p.duration_s, 1.0 / kirsch.ANALYSIS_RATE_HZ)
                x, dx = p.path_m(ta) * 1e3, p.velocity_m_per_s(ta) * 1e3
                for i in range(P):
                    Fi = np.interp(ta, t, F[i])
                    imp = identify(x, Fi - Fi[0], dx, kirsch.ANALYSIS_RATE_HZ, bw)
                    Fm = float(np.mean(Fi))
                    kd = lines[(A, bw)]["K"]
                    bd = lines[(A, bw)]["B"]
                    K_data = kd["slope"] * Fm + kd["intercept"]
                    B_data = bd["slope"] * Fm + bd["intercept"]
                    with np.errstate(divide="ignore", invalid="ignore"):
                        out[i, 2 * j] = np.log(imp.K_N_per_mm / K_data)
                        out[i, 2 * j + 1] = np.log(imp.B_N_s_per_mm / B_data)
            return out  # non-finite (K <= 0, no coherent band) -> the fit's penalty
        cols = []
        F0 = CAT_SOLEUS.max_isometric_force_N
        for p, (t, F) in zip(self.protocols, traces):
            td, Fd = p.meta["data_t_s"], p.meta["data_force_N"]
            cols.append(np.stack([np.interp(td, t, F[i]) for i in range(P)]) - Fd)
        return np.concatenate(cols, axis=1) / F0


def build(experiment: str, cells: object = "fit", allow_validation: bool = False
          ) -> BenchmarkCells:
    """The cells of a benchmark fit target; BenchmarkError (one line) for a bad request."""
    if experiment not in SUPPORTED:
        raise BenchmarkError(f"experiment={experiment!r} is not a benchmark fit target; "
                             f"choose {', '.join(SUPPORTED)}")
    if experiment == "kirsch1994":
        if cells == "fit":
            sel = [(A, bw, F) for A, bw in kirsch.FIT_CELLS for F in kirsch.FORCE_LEVELS_N]
        elif cells == "all":  # every cell with data (not 0.8 mm 90 Hz: no stiffness data)
            lines = kirsch.data_lines()
            sel = [c for c in kirsch.cells(False) if "K" in lines[(c[0], c[1])]]
        else:
            sel = _list(cells, 3, "[amplitude_mm, bandwidth_hz, force_N]")
        lines = kirsch.data_lines()
        bad = [c for c in sel if kirsch.split_of(c[0], c[1]) != "fit"]
        if bad and not allow_validation:
            raise BenchmarkError(_refusal(bad[0], experiment))
        for A, bw, F in sel:
            if (A, bw) not in lines:
                raise BenchmarkError(f"cells: {A:g} mm, {bw:g} Hz is not a Kirsch cell "
                                     "(amplitudes 0.4, 0.8, 1.6 mm; bandwidths 15, 35, 90 Hz)")
            if "K" not in lines[(A, bw)]:
                raise BenchmarkError(f"cells: {A:g} mm, {bw:g} Hz has no stiffness data")
            if not 0 < F <= 0.95 * CAT_SOLEUS.max_isometric_force_N:
                raise BenchmarkError(f"cells: force {F:g} N must be in (0, "
                                     f"{0.95 * CAT_SOLEUS.max_isometric_force_N:g}] N")
        act = {F: F / (CAT_SOLEUS.max_isometric_force_N * CAT_SOLEUS.cos_alpha)
               for _, _, F in sel}
        protos = [kirsch.kirsch_protocol(A, bw, act[F]) for A, bw, F in sel]
        labels = [f"{A:g}mm_{bw:g}Hz_{F:g}N_{q}" for A, bw, F in sel for q in ("logK",
                                                                            "logB")]
    else:
        if cells == "fit":
            sel = [9.0]
        elif cells == "all":
            sel = list(herzog_leonard.SPEEDS_MM_PER_S)
        else:
            sel = [float(v) for v in _list(cells, 0, "speed_mm_per_s")]
        for s in sel:
            if s not in herzog_leonard.SPEEDS_MM_PER_S:
                raise BenchmarkError(f"cells: speed {s:g} mm/s is not one of 3, 9, 27")
        bad = [s for s in sel if herzog_leonard.split_of(s) != "fit"]
        protos, labels = [], []
        for s in sel:
            tab = herzog_leonard.trace_table(s)
            for p in herzog_leonard.protocols(s):
                td = tab["time_s"]
                p.meta["data_t_s"] = td
                p.meta["data_force_N"] = tab[f"{p.meta['trial']}_force_N"]
                protos.append(p)
                labels += [f"{p.name}_t{t:.2f}" for t in td]
    if bad and not allow_validation:
        raise BenchmarkError(_refusal(bad[0], experiment))
    return BenchmarkCells(experiment, sel, protos, labels)


def _refusal(cell: object, experiment: str) -> str:
    return (f"cells: {cell!r} is a validation cell of {experiment} (BENCHMARKS.md); it never "
            "enters a fit unless the target says allow_validation: true")


def _list(cells: object, width: int, shape: str) -> list:
    if not isinstance(cells, list) or not cells:
        raise BenchmarkError(f"cells: give fit, all, or a list of {shape}")
    out = []
    for c in cells:
        if width:
            if not (isinstance(c, list) and len(c) == width
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                            for v in c)):
                raise BenchmarkError(f"cells: {c!r} is not {shape}")
            out.append(tuple(float(v) for v in c))
        else:
            if isinstance(c, bool) or not isinstance(c, (int, float)):
                raise BenchmarkError(f"cells: {c!r} is not a {shape}")
            out.append(float(c))
    return out
