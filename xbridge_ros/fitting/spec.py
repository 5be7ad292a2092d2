"""The YAML fit spec: which parameters to fit (bounds, log scaling), to which targets.

A spec file (see ``docs/fitting.md``)::

    name: skeletal_fast
    base: {preset: thesis, max_rate_per_s: 20000}   # HalfSarcomereParams.from_dict mapping
    dt_s: 1.0e-4                                     # model time step of every protocol
    parameters:                                      # name -> start, bounds, scaling
      attach_rate_per_s: {start: 2000, min: 100, max: 20000, log: true}
      detach_neg_x_nm:   {start: -2.5, min: -6, max: 0}
    targets:                                         # see xbridge_ros.fitting.targets
      - {kind: force_velocity, source: degroote_fregly, weight: 1}
    fit: {global: {popsize: 10, maxiter: 40}, local: {loss: soft_l1, max_nfev: 60}}

Every check raises :class:`~xbridge_ros.fitting.errors.FitError` with one line naming
the file and the key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..core.params import HalfSarcomereParams, ParameterError
from .errors import FitError, number

#: Parameter fields that cannot be fitted (strings, or the strain grid every batch shares).
NOT_FITTABLE = ("rate_set", "passive_mode", "description", "x_min_nm", "x_max_nm", "dx_nm")


@dataclass(frozen=True)
class FreeParameter:
    """One fitted parameter: its start value, bounds and scaling (values in its own unit)."""

    name: str
    start: float
    lower: float
    upper: float
    log: bool = False

    def to_internal(self, value: float | np.ndarray) -> float | np.ndarray:
        """The optimiser's coordinate: log10(value) for log-scaled parameters, else value."""
        return np.log10(value) if self.log else value

    def from_internal(self, z: float | np.ndarray) -> float | np.ndarray:
        """Inverse of :meth:`to_internal`."""
        return 10.0 ** z if self.log else z

    @property
    def internal_bounds(self) -> tuple[float, float]:
        """(lower, upper) in the optimiser's coordinate."""
        return (float(self.to_internal(self.lower)), float(self.to_internal(self.upper)))


@dataclass(frozen=True)
class GlobalOptions:
    """Options of the global stage (``differential_evolution``)."""

    enabled: bool = True
    popsize: int = 10
    maxiter: int = 30
    tol: float = 1e-3
    mutation: tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7
    init: str = "latinhypercube"
    chunk_size: int = 32
    """Parameter sets per batch task (the Dask path sends one task per chunk)."""


@dataclass(frozen=True)
class LocalOptions:
    """Options of the local stage (``least_squares``)."""

    enabled: bool = True
    loss: str = "soft_l1"
    f_scale: float = 1.0
    max_nfev: int = 50
    fd_step: float = 1e-4
    """Forward-difference step in the optimiser's coordinates (relative to max(1, |z|))."""


@dataclass(frozen=True)
class DtCheck:
    """Time-step convergence as part of the objective.

    The curve targets named in ``targets`` are also run at the finer ``dt_s``. With d_i =
    value_i at the spec's dt - value_i at dt_s, residual i is sqrt(weight / m)
    sign(d_i) max(0, |d_i| - tolerance) / tolerance: step-size dependence within
    ``tolerance`` (in the targets' units: fractions of isometric force for normalised
    curves) costs nothing, and a set whose every point is off by twice the tolerance costs
    ``weight`` / 2.
    """

    dt_s: float
    tolerance: float = 0.02
    weight: float = 1.0
    targets: tuple[str, ...] = ()


@dataclass
class FitSpec:
    """A loaded, validated fit spec."""

    name: str
    source: str
    base: HalfSarcomereParams
    dt_s: float
    parameters: tuple[FreeParameter, ...]
    targets: tuple[Any, ...]
    global_options: GlobalOptions = field(default_factory=GlobalOptions)
    local_options: LocalOptions = field(default_factory=LocalOptions)
    seed: int = 0
    description: str = ""
    raw: dict[str, Any] = field(default_factory=dict)
    dt_check: DtCheck | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """The fitted parameters' names, in order."""
        return tuple(p.name for p in self.parameters)

    @property
    def start_internal(self) -> np.ndarray:
        """The start point in the optimiser's coordinates."""
        return np.array([p.to_internal(p.start) for p in self.parameters], dtype=float)

    @property
    def internal_bounds(self) -> list[tuple[float, float]]:
        """Bounds in the optimiser's coordinates."""
        return [p.internal_bounds for p in self.parameters]

    def values(self, z: np.ndarray) -> dict[str, float]:
        """Parameter values (own units) of one internal point z."""
        return {p.name: float(p.from_internal(zi)) for p, zi in zip(self.parameters, z)}

    def params_at(self, z: np.ndarray) -> HalfSarcomereParams:
        """The full parameter set at internal point z (raises ParameterError if invalid)."""
        return self.base.replace(**self.values(z))


def _mapping(where: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise FitError(f"{where}: expected a mapping, got {type(value).__name__}")
    return dict(value)


def _check_keys(where: str, data: Mapping[str, Any], allowed: tuple[str, ...]) -> None:
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise FitError(f"{where}: unknown key(s) {', '.join(unknown)} "
                       f"(allowed: {', '.join(allowed)})")


def parse_parameter(where: str, name: str, data: Any,
                    base: HalfSarcomereParams) -> FreeParameter:
    """One entry of ``parameters:`` (``start`` defaults to the base value)."""
    known = {f.name for f in fields(HalfSarcomereParams)}
    if name not in known:
        raise FitError(f"{where}: {name!r} is not a parameter of HalfSarcomereParams")
    if name in NOT_FITTABLE:
        raise FitError(f"{where}: {name!r} cannot be fitted (not a number, or the strain "
                       "grid, which every cell of a batch shares)")
    if not isinstance(getattr(base, name), float):
        raise FitError(f"{where}: {name!r} is not a numeric parameter")
    d = _mapping(where, data)
    _check_keys(where, d, ("start", "min", "max", "log"))
    for key in ("min", "max"):
        if key not in d:
            raise FitError(f"{where}: needs '{key}' (a bound)")
    lo, hi = number(f"{where}.min", d["min"]), number(f"{where}.max", d["max"])
    start = number(f"{where}.start", d["start"]) if "start" in d else float(getattr(base, name))
    log = d.get("log", False)
    if not isinstance(log, bool):
        raise FitError(f"{where}.log: {log!r} is not true or false")
    if not lo < hi:
        raise FitError(f"{where}: min={lo!r} must be below max={hi!r}")
    if not lo <= start <= hi:
        raise FitError(f"{where}: bounds [{lo!r}, {hi!r}] exclude the start value {start!r}")
    if log and lo <= 0:
        raise FitError(f"{where}: log scaling needs min > 0, got {lo!r}")
    return FreeParameter(name=name, start=start, lower=lo, upper=hi, log=log)


def _options(where: str, data: Any, cls: type) -> Any:
    d = _mapping(where, data)
    names = tuple(f.name for f in fields(cls))
    _check_keys(where, d, names)
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        if f.name not in d:
            continue
        v = d[f.name]
        default = f.default
        if isinstance(default, bool):
            if not isinstance(v, bool):
                raise FitError(f"{where}.{f.name}: {v!r} is not true or false")
        elif isinstance(default, int):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise FitError(f"{where}.{f.name}: {v!r} must be a whole number >= 1")
        elif isinstance(default, float):
            v = number(f"{where}.{f.name}", v)
            if v <= 0 and f.name != "recombination":
                raise FitError(f"{where}.{f.name}: {v!r} must be > 0")
        elif isinstance(default, tuple):
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                v = (float(v), float(v))
            if not (isinstance(v, (list, tuple)) and len(v) == 2):
                raise FitError(f"{where}.{f.name}: {v!r} must be a number or [lo, hi]")
            v = tuple(number(f"{where}.{f.name}", x) for x in v)
        elif isinstance(default, str):
            if not isinstance(v, str):
                raise FitError(f"{where}.{f.name}: {v!r} is not a string")
        kwargs[f.name] = v
    if cls is LocalOptions and kwargs.get("loss", "soft_l1") not in (
            "linear", "soft_l1", "huber", "cauchy", "arctan"):
        raise FitError(f"{where}.loss: {kwargs['loss']!r} is not one of linear, soft_l1, "
                       "huber, cauchy, arctan")
    return cls(**kwargs)


def spec_from_dict(data: Any, source: str = "<dict>",
                   base_dir: Path | None = None, *, allow_truncated: bool = False) -> FitSpec:
    """Validate a spec mapping (as loaded from YAML); paths are relative to ``base_dir``.
    ``allow_truncated``: accept recording targets without their MCAP footer (writer
    killed), using their complete chunks (``xbridge fit --allow-truncated``)."""
    from .targets import parse_target

    where = source
    d = _mapping(where, data)
    _check_keys(where, d, ("name", "description", "base", "dt_s", "parameters", "targets",
                           "fit", "seed", "dt_check"))
    name = d.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise FitError(f"{where}: name must be a non-empty string")
    try:
        base_raw = d.get("base", {})
        if isinstance(base_raw, str):
            base = HalfSarcomereParams.from_yaml((base_dir or Path.cwd()) / base_raw)
        else:
            base = HalfSarcomereParams.from_dict(_mapping(f"{where}: base", base_raw))
    except ParameterError as exc:
        raise FitError(f"{where}: base: {exc}") from None
    dt = number(f"{where}: dt_s", d.get("dt_s", 1e-3))
    if not 0 < dt <= 0.1:
        raise FitError(f"{where}: dt_s={dt!r} must be in (0, 0.1] s")
    praw = _mapping(f"{where}: parameters", d.get("parameters"))
    if not praw:
        raise FitError(f"{where}: parameters: name at least one parameter to fit")
    params = tuple(parse_parameter(f"{where}: parameters.{k}", k, v, base)
                   for k, v in praw.items())
    try:
        base.replace(**{p.name: p.start for p in params})
    except ParameterError as exc:
        raise FitError(f"{where}: the start values are not a valid parameter set: {exc}") \
            from None
    traw = d.get("targets")
    if not isinstance(traw, list) or not traw:
        raise FitError(f"{where}: targets: give a list of at least one target")
    targets = tuple(parse_target(f"{where}: targets[{i}]", t, base_dir or Path.cwd(),
                                 allow_truncated=allow_truncated)
                    for i, t in enumerate(traw))
    names = [t.name for t in targets]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise FitError(f"{where}: targets: duplicate name(s) {', '.join(dup)}")
    fit = _mapping(f"{where}: fit", d.get("fit", {}))
    _check_keys(f"{where}: fit", fit, ("global", "local"))
    g = _options(f"{where}: fit.global", fit.get("global", {}), GlobalOptions)
    loc = _options(f"{where}: fit.local", fit.get("local", {}), LocalOptions)
    seed = d.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise FitError(f"{where}: seed={seed!r} must be a whole number >= 0")
    desc = d.get("description", "")
    if not isinstance(desc, str):
        raise FitError(f"{where}: description must be a string")
    check = None
    if d.get("dt_check") is not None:
        check = _dt_check(f"{where}: dt_check", d["dt_check"], dt, targets)
    return FitSpec(name=name, source=source, base=base, dt_s=dt, parameters=params,
                   targets=targets, global_options=g, local_options=loc, seed=seed,
                   description=desc.strip(), raw=d, dt_check=check)


def _dt_check(where: str, data: Any, dt: float, targets: tuple[Any, ...]) -> DtCheck:
    c = _mapping(where, data)
    _check_keys(where, c, ("dt_s", "tolerance", "weight", "targets"))
    fine = number(f"{where}.dt_s", c.get("dt_s"))
    if not 0 < fine < dt:
        raise FitError(f"{where}.dt_s={fine!r} must be > 0 and below the spec's dt_s={dt!r}")
    tol = number(f"{where}.tolerance", c.get("tolerance", 0.02))
    w = number(f"{where}.weight", c.get("weight", 1.0))
    if tol <= 0 or w <= 0:
        raise FitError(f"{where}: tolerance and weight must be > 0")
    curve = [t.name for t in targets if t.kind in ("force_length", "force_velocity")]
    names = c.get("targets", curve)
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
        raise FitError(f"{where}.targets: give a list of target names")
    bad = [n for n in names if n not in curve]
    if bad:
        raise FitError(f"{where}.targets: {', '.join(bad)} is not a force_length or "
                       f"force_velocity target of this spec ({', '.join(curve) or 'none'})")
    return DtCheck(dt_s=fine, tolerance=tol, weight=w, targets=tuple(names))


def load_spec(path: str | Path, *, allow_truncated: bool = False) -> FitSpec:
    """Load and validate a YAML fit spec (relative paths in it are relative to the file;
    ``allow_truncated`` as for :func:`spec_from_dict`)."""
    from ..core.yaml_files import load_yaml_mapping

    path = Path(path)
    data = load_yaml_mapping(path, "fit spec", FitError)
    return spec_from_dict(data, str(path), path.parent, allow_truncated=allow_truncated)
