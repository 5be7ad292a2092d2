"""Fit targets, each with the protocol that measures it in the model.

A target gives (a) the model inputs of the cells one parameter set needs
(:class:`Protocol`: activation and command length per step, start lengths), (b) the
data to match and (c) how to read the model's value of each data point from the force
of those cells. Every protocol ends on the same step as every other (shorter ones are
preceded by rest: activation 0 at the start length, which leaves a model at rest exactly
as it is), so the cells of all targets and all parameter sets of a population run as one
:class:`~xbridge_ros.core.model.HalfSarcomereBatch`.

Kinds (YAML ``kind:``; lengths nm, time s, stress N m^-2, velocity L0/s, + = shortening):

``force_length``
    Isometric holds: from rest, activation ``f_act`` at each length for ``settle_s``;
    the force of the last step is the model value. ``normalize: isometric`` (default)
    divides it by the force of a reference cell held the same way at L0 (the data are then
    fractions of isometric force); ``normalize: none`` compares stresses. Data: ``points``
    ([[L_nm, value], ...]) or ``source: degroote_fregly`` (the active force-length curve
    of :mod:`xbridge_ros.core.hill` at ``lengths_nm``, times ``sigma_max_N_per_m2`` when
    not normalised).
``force_velocity``
    Steady-state force-velocity by long ramps (length control): isometric at activation
    ``f_act``, then shortening (or lengthening) at constant velocity v so that the command
    reaches ``read_length_nm`` (default L0) on the last step, after a ramp of
    ``ramp_nm`` (default 100 nm) or ``max_ramp_s`` (default 0.1 s), whichever is shorter
    in time, and at least ``min_ramp_s`` (default 0.01 s): long enough that the bound
    distribution has reached its steady state (check with
    :func:`xbridge_ros.fitting.curves.steady_state_check`), not a transient read 25 ms
    into a 50 ms ramp. The value is the force of the last step over the isometric force of
    a reference cell held at ``read_length_nm``. A half-sarcomere ramped faster than it
    can shorten falls slack and bears 0. Data: ``points`` ([[v_L0_per_s, F/F_iso], ...])
    or ``source: degroote_fregly`` with ``v_max_L0_per_s`` (default 10) at
    ``velocities_L0_per_s``.
``timeseries``
    A CSV file with columns ``t, f_act, cmd_length[, force_cmd], force`` (s, 0..1, nm,
    -, N m^-2); uniform time steps, each a whole number k of model steps dt_s. The model
    starts at rest at the first row's ``cmd_length``; row i's inputs are held for the k
    steps that end at ``t_i``, and the force of the last of them is compared with
    ``force_i``. Force-controlled rows (a ``force_cmd`` column with values) are not fitted
    by the batch: an error says so.
``recording``
    An MCAP recording of muscle_node in length mode with direct activation (``xbridge``
    metadata, as :mod:`xbridge_ros.replay` reads it): its applied records (activation and
    command per tick) are the inputs, the recorded ``force`` output of every tick the
    target (as stress; divided by the tick's area where one was set). The recording's
    ``dt_s`` must equal the spec's.

``benchmark``
    Cells of a benchmark experiment (``experiment: kirsch1994 | herzog_leonard2002``,
    ``cells: fit | all | [...]``, ``allow_validation``; see
    :mod:`xbridge_ros.benchmark.fit_target`); validation cells are refused unless
    ``allow_validation: true``.

Every target has ``name`` (default its kind and index), ``weight`` (default 1) and
``scale`` (the unit of its residuals; default 1 for normalised curves, else the largest
|force| of the data). Residual i of a target is sqrt(weight / m) (model_i - data_i) /
scale, so a target's squared sum is its weight times its mean squared scaled error.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.hill import HillMuscle
from ..core.params import HalfSarcomereParams
from ..experiments.steady_state import ramp_durations_s, steady_ramp_inputs
from .errors import FitError, number

#: Fewest data points a target may have.
MIN_POINTS = 3
KINDS = ("force_length", "force_velocity", "timeseries", "recording", "benchmark")


@dataclass
class Protocol:
    """The cells one parameter set needs for a target.

    ``f_act`` and ``cmd_length_nm`` have shape (T, n): T steps of the spec's dt_s,
    n cells; ``initial_length_nm`` shape (n,).
    """

    f_act: np.ndarray
    cmd_length_nm: np.ndarray
    initial_length_nm: np.ndarray

    @property
    def n_steps(self) -> int:
        return int(self.f_act.shape[0])

    @property
    def n_cells(self) -> int:
        return int(self.f_act.shape[1])

    def padded(self, T: int) -> tuple[np.ndarray, np.ndarray]:
        """Inputs of T >= n_steps steps: rest (activation 0 at the start length) first."""
        pad = T - self.n_steps
        if pad < 0:
            raise ValueError("cannot pad to fewer steps")
        fa = np.concatenate([np.zeros((pad, self.n_cells)), self.f_act])
        cmd = np.concatenate([np.broadcast_to(self.initial_length_nm, (pad, self.n_cells)),
                              self.cmd_length_nm])
        return fa, cmd


@dataclass
class Target:
    """Base of every target kind (see the module docstring)."""

    name: str
    kind: str
    weight: float
    x: np.ndarray
    """The data's abscissa (length nm, velocity L0/s, or time s)."""
    data: np.ndarray
    """The values to match (fraction of isometric force, or N m^-2)."""
    scale: float
    x_label: str = ""
    y_label: str = ""
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def n_points(self) -> int:
        return int(self.data.size)

    def protocol(self, dt_s: float, base: HalfSarcomereParams) -> Protocol:  # pragma: no cover
        raise NotImplementedError

    def model_values(self, force: np.ndarray) -> np.ndarray:
        """(P, m) model values from the force (T_target, P, n) of this target's cells."""
        raise NotImplementedError  # pragma: no cover

    def residuals(self, force: np.ndarray) -> np.ndarray:
        """(P, m) scaled, weighted residuals."""
        model = self.model_values(force)
        return math.sqrt(self.weight / self.n_points) * (model - self.data) / self.scale


# ----------------------------------------------------------------------- curves
@dataclass
class ForceLengthTarget(Target):
    f_act: float = 1.0
    settle_s: float = 0.3
    normalize: bool = True

    def protocol(self, dt_s: float, base: HalfSarcomereParams) -> Protocol:
        n = max(1, int(round(self.settle_s / dt_s)))
        L = np.append(self.x, base.optimal_length_nm)  # last cell: the reference at L0
        fa = np.full((n, L.size), self.f_act)
        return Protocol(fa, np.broadcast_to(L, (n, L.size)).copy(), L.copy())

    def model_values(self, force: np.ndarray) -> np.ndarray:
        last = force[-1]
        return last[:, :-1] / last[:, -1:] if self.normalize else last[:, :-1]


@dataclass
class ForceVelocityTarget(Target):
    f_act: float = 1.0
    settle_s: float = 0.1
    ramp_nm: float = 100.0
    max_ramp_s: float = 0.1
    min_ramp_s: float = 0.01
    read_length_nm: float = 0.0

    def ramp_durations_s(self, base: HalfSarcomereParams) -> np.ndarray:
        return ramp_durations_s(self.x, base.optimal_length_nm, self.ramp_nm,
                                self.max_ramp_s, self.min_ramp_s)

    def protocol(self, dt_s: float, base: HalfSarcomereParams) -> Protocol:
        fa, cmd = steady_ramp_inputs(self.x, dt_s, base.optimal_length_nm, self.f_act,
                                     self.settle_s, self.ramp_nm, self.max_ramp_s,
                                     self.min_ramp_s, self.read_length_nm)
        if np.any(cmd <= 0):
            raise FitError(f"target {self.name!r}: a ramp would need a length <= 0 nm; "
                           "shorten ramp_nm or max_ramp_s")
        return Protocol(fa, cmd, cmd[0].copy())

    def model_values(self, force: np.ndarray) -> np.ndarray:
        last = force[-1]
        return last[:, :-1] / last[:, -1:]


# ------------------------------------------------------------------ time series
@dataclass
class SeriesTarget(Target):
    """A time series (CSV or recording): per-step inputs, force read at sample ends."""

    step_f_act: np.ndarray = field(default_factory=lambda: np.empty(0))
    step_cmd_nm: np.ndarray = field(default_factory=lambda: np.empty(0))
    read_rows: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=int))
    sample_dt_s: float = 0.0
    steps_per_sample: int = 1

    def protocol(self, dt_s: float, base: HalfSarcomereParams) -> Protocol:
        if self.kind == "timeseries":
            k = self.sample_dt_s / dt_s
            if abs(k - round(k)) > 1e-6 * max(1.0, k) or round(k) < 1:
                raise FitError(f"target {self.name!r}: the time step of its data "
                               f"({self.sample_dt_s:g} s) is not a whole number of model "
                               f"steps dt_s={dt_s:g} s")
            k = int(round(k))
            fa = np.repeat(self.step_f_act, k)
            cmd = np.repeat(self.step_cmd_nm, k)
            self.read_rows = (np.arange(self.step_f_act.size) + 1) * k - 1
            self.steps_per_sample = k
            L0 = float(self.step_cmd_nm[0])
        else:
            if abs(self.options["dt_s"] - dt_s) > 1e-12 * dt_s:
                raise FitError(f"target {self.name!r}: the recording's dt_s "
                               f"({self.options['dt_s']:g} s) differs from the spec's "
                               f"dt_s={dt_s:g} s")
            fa, cmd, L0 = self.step_f_act, self.step_cmd_nm, self.options["initial_length_nm"]
        return Protocol(fa[:, None].copy(), cmd[:, None].copy(), np.array([L0]))

    def model_values(self, force: np.ndarray) -> np.ndarray:
        return force[self.read_rows, :, 0].T


# ---------------------------------------------------------------------- parsing
def _numbers(where: str, values: Any) -> np.ndarray:
    if not isinstance(values, (list, tuple)):
        raise FitError(f"{where}: expected a list of numbers")
    arr = np.array([number(f"{where}[{i}]", v) if v is not None else math.nan
                    for i, v in enumerate(values)], dtype=float)
    return arr


def _points(where: str, pts: Any) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(pts, (list, tuple)):
        raise FitError(f"{where}: expected a list of [x, value] pairs")
    xs, ys = [], []
    for i, p in enumerate(pts):
        if not (isinstance(p, (list, tuple)) and len(p) == 2):
            raise FitError(f"{where}[{i}]: {p!r} is not an [x, value] pair")
        for v in p:
            if v is None or (isinstance(v, str) and v.strip().lower() in ("nan", ".nan")):
                raise FitError(f"{where}[{i}]: NaN in a data point")
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise FitError(f"{where}[{i}]: {v!r} is not a number")
        xs.append(float(p[0]))
        ys.append(float(p[1]))
    return np.array(xs), np.array(ys)


def _check_data(where: str, x: np.ndarray, y: np.ndarray) -> None:
    for label, a in (("abscissa", x), ("value", y)):
        bad = ~np.isfinite(a)
        if np.any(bad):
            raise FitError(f"{where}: NaN or infinite {label} at point {int(np.argmax(bad))}")
    if y.size < MIN_POINTS:
        raise FitError(f"{where}: {y.size} data point(s); a target needs at least "
                       f"{MIN_POINTS}")


_COMMON = ("kind", "name", "weight", "scale")


def parse_target(where: str, data: Any, base_dir: Path, *,
                 allow_truncated: bool = False) -> Target:
    """One entry of ``targets:`` (see the module docstring)."""
    if not isinstance(data, dict):
        raise FitError(f"{where}: expected a mapping")
    kind = data.get("kind")
    if kind not in KINDS:
        raise FitError(f"{where}: kind={kind!r} is not one of {', '.join(KINDS)}")
    name = data.get("name", f"{kind}_{data.get('experiment')}" if kind == "benchmark"
                    else f"{kind}")
    if not isinstance(name, str) or not name:
        raise FitError(f"{where}: name must be a non-empty string")
    weight = number(f"{where}.weight", data.get("weight", 1.0), positive=True)
    where = f"{where} ({name})"
    if kind in ("force_length", "force_velocity"):
        return _parse_curve(where, kind, name, weight, data)
    if kind == "benchmark":
        return _parse_benchmark(where, name, weight, data)
    return _parse_series(where, kind, name, weight, data, base_dir, allow_truncated)


def _allowed(where: str, data: dict, extra: tuple[str, ...]) -> None:
    unknown = sorted(set(data) - set(_COMMON) - set(extra))
    if unknown:
        raise FitError(f"{where}: unknown key(s) {', '.join(unknown)} "
                       f"(allowed: {', '.join(_COMMON + extra)})")


def _parse_curve(where: str, kind: str, name: str, weight: float, d: dict) -> Target:
    fl = kind == "force_length"
    extra = ("source", "points", "f_act", "settle_s") + (
        ("lengths_nm", "normalize", "sigma_max_N_per_m2", "L0_nm") if fl else
        ("velocities_L0_per_s", "v_max_L0_per_s", "ramp_nm", "max_ramp_s", "min_ramp_s",
         "read_length_nm", "L0_nm"))
    _allowed(where, d, extra)
    source = d.get("source")
    if (source is None) == ("points" not in d):
        raise FitError(f"{where}: give either points or source: degroote_fregly")
    normalize = True
    if fl:
        nz = d.get("normalize", "isometric")
        if nz not in ("isometric", "none"):
            raise FitError(f"{where}.normalize: {nz!r} is not isometric or none")
        normalize = nz == "isometric"
    L0 = number(f"{where}.L0_nm", d.get("L0_nm", 1160.0), positive=True)
    if source is not None:
        if source != "degroote_fregly":
            raise FitError(f"{where}.source: {source!r} is not degroote_fregly")
        if fl:
            x = _numbers(f"{where}.lengths_nm", d.get(
                "lengths_nm", [700, 800, 900, 1000, 1100, 1160, 1250, 1350, 1450, 1550,
                               1650, 1750]))
            sigma = number(f"{where}.sigma_max_N_per_m2", d.get("sigma_max_N_per_m2", 1.62e5),
                         positive=True)
            hill = HillMuscle(L0_nm=L0, sigma_max_N_per_m2=sigma)
            _check_data(where, x, x)
            if np.any(x <= 0):
                raise FitError(f"{where}.lengths_nm: lengths must be > 0 nm")
            y = np.asarray(hill.active_force_length(x), dtype=float)
            if not normalize:
                y = y * sigma
        else:
            vmax = number(f"{where}.v_max_L0_per_s", d.get("v_max_L0_per_s", 10.0),
                        positive=True)
            x = _numbers(f"{where}.velocities_L0_per_s", d.get(
                "velocities_L0_per_s", list(np.round(np.linspace(0, 1, 11) * vmax, 6))))
            _check_data(where, x, x)
            y = np.asarray(HillMuscle(L0_nm=L0, v_max_L0_per_s=vmax).force_velocity(x),
                           dtype=float)
    else:
        x, y = _points(f"{where}.points", d["points"])
    _check_data(where, x, y)
    scale = d.get("scale")
    scale = number(f"{where}.scale", scale, positive=True) if scale is not None else (
        1.0 if normalize else float(np.max(np.abs(y))) or 1.0)
    f_act = number(f"{where}.f_act", d.get("f_act", 1.0))
    if not 0 < f_act <= 1:
        raise FitError(f"{where}.f_act: {f_act!r} must be in (0, 1]")
    if fl:
        if np.any(x <= 0):
            raise FitError(f"{where}: lengths must be > 0 nm")
        return ForceLengthTarget(
            name=name, kind=kind, weight=weight, x=x, data=y, scale=scale,
            x_label="half-sarcomere length (nm)",
            y_label="F / F_iso(L0)" if normalize else "stress (N m^-2)", f_act=f_act,
            settle_s=number(f"{where}.settle_s", d.get("settle_s", 0.3), positive=True),
            normalize=normalize)
    t = ForceVelocityTarget(
        name=name, kind=kind, weight=weight, x=x, data=y, scale=scale,
        x_label="shortening velocity (L0/s)", y_label="F / F_iso", f_act=f_act,
        settle_s=number(f"{where}.settle_s", d.get("settle_s", 0.1), positive=True),
        ramp_nm=number(f"{where}.ramp_nm", d.get("ramp_nm", 100.0), positive=True),
        max_ramp_s=number(f"{where}.max_ramp_s", d.get("max_ramp_s", 0.1), positive=True),
        min_ramp_s=number(f"{where}.min_ramp_s", d.get("min_ramp_s", 0.01), positive=True),
        read_length_nm=number(f"{where}.read_length_nm", d.get("read_length_nm", 0.0)))
    if t.min_ramp_s > t.max_ramp_s:
        raise FitError(f"{where}: min_ramp_s must not exceed max_ramp_s")
    return t


def read_timeseries_csv(path: Path, where: str) -> dict[str, np.ndarray]:
    """Columns of a time-series CSV (``#`` lines are comments); checked for NaN."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as h:
            rows = [r for r in csv.reader(line for line in h if not line.startswith("#"))
                    if r and any(c.strip() for c in r)]
    except OSError as exc:
        raise FitError(f"{where}: cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise FitError(f"{where}: {path} is not UTF-8 text") from None
    if not rows:
        raise FitError(f"{where}: {path} is empty")
    header = [c.strip() for c in rows[0]]
    need = ("t", "f_act", "cmd_length", "force")
    missing = [c for c in need if c not in header]
    if missing:
        raise FitError(f"{where}: {path} lacks column(s) {', '.join(missing)} "
                       f"(needs t, f_act, cmd_length[, force_cmd], force)")
    cols: dict[str, list[float]] = {c: [] for c in header}
    for i, r in enumerate(rows[1:], start=2):
        if len(r) != len(header):
            raise FitError(f"{where}: {path} line {i} has {len(r)} fields, the header "
                           f"{len(header)}")
        for c, v in zip(header, r):
            v = v.strip()
            try:
                cols[c].append(float(v) if v else math.nan)
            except ValueError:
                raise FitError(f"{where}: {path} line {i}: {c}={v!r} is not a number") \
                    from None
    out = {c: np.array(v, dtype=float) for c, v in cols.items()}
    for c in need:
        bad = ~np.isfinite(out[c])
        if np.any(bad):
            raise FitError(f"{where}: {path}: NaN or empty {c} in data row "
                           f"{int(np.argmax(bad)) + 1}")
    return out


def _parse_series(where: str, kind: str, name: str, weight: float, d: dict,
                  base_dir: Path, allow_truncated: bool = False) -> Target:
    key = "csv" if kind == "timeseries" else "mcap"
    _allowed(where, d, (key,))
    if not isinstance(d.get(key), str):
        raise FitError(f"{where}: needs {key}: PATH")
    path = Path(d[key])
    if not path.is_absolute():
        path = base_dir / path
    if kind == "timeseries":
        cols = read_timeseries_csv(path, where)
        if "force_cmd" in cols and np.any(np.isfinite(cols["force_cmd"])):
            raise FitError(f"{where}: {path} has force_cmd values (force control); the batch "
                           "fit replays length control only: give cmd_length and leave "
                           "force_cmd empty")
        t, fa, cmd, F = cols["t"], cols["f_act"], cols["cmd_length"], cols["force"]
        _check_data(where, t, F)
        h = np.diff(t)
        if np.any(h <= 0) or np.ptp(h) > 1e-6 * float(np.mean(h)):
            raise FitError(f"{where}: {path}: the time column must rise in equal steps")
        if np.any((fa < 0) | (fa > 1)):
            raise FitError(f"{where}: {path}: f_act must be in [0, 1]")
        if np.any(cmd <= 0):
            raise FitError(f"{where}: {path}: cmd_length must be > 0 nm")
        opts = {"path": str(path)}
        return SeriesTarget(name=name, kind=kind, weight=weight, x=t - t[0] + h[0], data=F,
                            scale=_scale(where, d, F), x_label="time (s)",
                            y_label="stress (N m^-2)", step_f_act=fa, step_cmd_nm=cmd,
                            sample_dt_s=float(np.mean(h)), options=opts)
    return _parse_recording(where, name, weight, d, path, allow_truncated)


def _scale(where: str, d: dict, F: np.ndarray) -> float:
    if d.get("scale") is not None:
        return number(f"{where}.scale", d["scale"], positive=True)
    return float(np.max(np.abs(F))) or 1.0


def _at_rest(info: Any) -> bool:
    """True when the recording's start state is the rest state (no head bound)."""
    state = info.start_state
    if info.start_state_kind == "driver":
        state = state.get("mech", {})
    n = np.asarray(state.get("n", np.ones(1)))
    return bool(np.all(n == 0)) and info.start_steps_since_reset == 0


def _parse_recording(where: str, name: str, weight: float, d: dict, path: Path,
                     allow_truncated: bool = False) -> Target:
    from ..recording import RecordingError
    from ..replay import ReplayError, applied_array, load_run
    from ..runtime.modes import is_plain_length_mode

    try:
        rec, info = load_run(path, need_outputs=True, allow_truncated=allow_truncated)
        t_ns, applied = applied_array(rec, info)
    except (RecordingError, ReplayError) as exc:
        raise FitError(f"{where}: {exc}") from None
    if not is_plain_length_mode(info.driver_config):
        cfg = info.driver_config
        raise FitError(f"{where}: {path} was recorded in {cfg.mode} mode with "
                       f"{cfg.activation} activation{' and a spindle' if cfg.spindle else ''};"
                       " the fit replays length mode with direct activation only")
    if info.start_state is not None and not _at_rest(info):
        raise FitError(f"{where}: {path} starts mid-run (~/record started after the model "
                       "had run); fit a recording that starts from rest")
    idx = {f: i for i, f in enumerate(info.applied_fields)}
    if np.any(applied[1:, idx["reset_flag"]] != 0):
        raise FitError(f"{where}: {path} resets the model mid-recording; fit one run "
                       "without resets")
    msgs = rec.messages[info.output_topics["force"]]
    if rec.truncated and len(msgs) == len(applied) - 1:  # the cut fell inside the last tick
        t_ns, applied = t_ns[:-1], applied[:-1]
    if len(msgs) != len(applied):
        raise FitError(f"{where}: {path}: {len(msgs)} force messages for "
                       f"{len(applied)} applied ticks")
    F = np.fromiter((m[1] for m in msgs), dtype=float, count=len(msgs))
    area = applied[:, idx["cross_section_area_m2"]] if "cross_section_area_m2" in idx \
        else np.zeros(len(applied))
    F = np.where(area > 0, F / np.where(area > 0, area, 1.0), F)
    counts = applied[:, idx["n_steps"]].astype(np.int64)
    keep = counts > 0
    t = (t_ns - t_ns[0]) * 1e-9
    _check_data(where, t[keep], F[keep])
    fa = np.repeat(applied[:, idx["f_act"]], counts)
    cmd = np.repeat(applied[:, idx["cmd_length_nm"]], counts)
    rows = (np.cumsum(counts) - 1)[keep]
    opts = {"path": str(path), "dt_s": info.dt_s,
            "initial_length_nm": info.driver_config.initial_hs_length_nm}
    return SeriesTarget(name=name, kind="recording", weight=weight, x=t[keep], data=F[keep],
                        scale=_scale(where, d, F[keep]), x_label="time (s)",
                        y_label="stress (N m^-2)", step_f_act=fa, step_cmd_nm=cmd,
                        read_rows=rows, options=opts)


# ------------------------------------------------------------------- benchmark
@dataclass
class BenchmarkTarget(Target):
    """A benchmark experiment's cells (:mod:`xbridge_ros.benchmark.fit_target`)."""

    cells: Any = None
    dt_s: float = 0.0

    def protocol(self, dt_s: float, base: HalfSarcomereParams) -> Protocol:
        self.dt_s = dt_s
        fa, cmd, L = self.cells.protocol(dt_s, base.optimal_length_nm)
        return Protocol(fa, cmd, L)

    def model_values(self, force: np.ndarray) -> np.ndarray:
        return self.cells.values(force, self.dt_s)


def _parse_benchmark(where: str, name: str, weight: float, d: dict) -> Target:
    """``{kind: benchmark, experiment: kirsch1994, cells: fit[, allow_validation: true]}``:
    residuals log(K/K_data), log(B/B_data) (Kirsch) or (F - F_data) / F0 (Herzog &
    Leonard); validation cells are refused unless allow_validation is true."""
    from ..benchmark import BenchmarkError
    from ..benchmark.fit_target import build

    _allowed(where, d, ("experiment", "cells", "allow_validation"))
    allow = d.get("allow_validation", False)
    if not isinstance(allow, bool):
        raise FitError(f"{where}: allow_validation must be true or false")
    try:
        cells = build(d.get("experiment"), d.get("cells", "fit"), allow)
    except BenchmarkError as exc:
        raise FitError(f"{where}: {exc}") from None
    n = cells.n_points
    return BenchmarkTarget(name=name, kind="benchmark", weight=weight, x=np.arange(n),
                           data=np.zeros(n), scale=number(f"{where}.scale",
                                                          d.get("scale", 1.0), True),
                           x_label="point", y_label="residual", cells=cells)
