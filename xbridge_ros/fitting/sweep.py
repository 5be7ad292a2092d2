"""Parameter sweeps of an experiment: ``xbridge experiment NAME --sweep PARAM=VALUES``.

A sweep runs one experiment protocol once per point of a grid of model parameters (the
cartesian product of the values given for each parameter; they replace the protocol's
``params`` entries). Each point is one protocol run, i.e. one batch of all its variants,
and one task when the sweep runs on Dask (a LocalCluster of N worker processes, or a
scheduler's cluster); the summaries are the same floats either way. Writes
``NAME_sweep.json`` (every point's parameters and analysis summary) and ``NAME_sweep.csv``
(one row per point: the parameters and the summary's scalar numbers, nested keys joined
with ``.``).

Values: ``k_cb_N_per_m=0.001,0.002`` (a list) or ``x_ps_nm=linspace(2,8,4)`` /
``attach_rate_per_s=geomspace(100,1000,3)``.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import re
import time
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from ..core.params import HalfSarcomereParams, ParameterError
from .errors import FitError

_SPACE = re.compile(r"^(linspace|geomspace)\(([^,]+),([^,]+),([^,]+)\)$")


def parse_sweep(items: list[str]) -> dict[str, list[float]]:
    """``["NAME=V1,V2", "NAME=linspace(a,b,n)"]`` -> {name: values}; one clear error each."""
    known = {f.name: f for f in fields(HalfSarcomereParams)}
    grid: dict[str, list[float]] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name, text = name.strip(), text.replace(" ", "")
        if not sep or not name or not text:
            raise FitError(f"--sweep {item!r}: expected NAME=V1,V2,... or "
                           "NAME=linspace(a,b,n)")
        if name not in known or not isinstance(getattr(HalfSarcomereParams(), name), float):
            raise FitError(f"--sweep {item!r}: {name!r} is not a numeric parameter of "
                           "HalfSarcomereParams")
        if name in grid:
            raise FitError(f"--sweep {item!r}: {name} is swept twice")
        m = _SPACE.match(text)
        try:
            if m:
                a, b, n = float(m.group(2)), float(m.group(3)), float(m.group(4))
                if n != int(n) or n < 1:
                    raise ValueError("the count must be a whole number >= 1")
                fn = np.linspace if m.group(1) == "linspace" else np.geomspace
                values = [float(v) for v in fn(a, b, int(n))]
            else:
                try:
                    values = [float(v) for v in text.split(",")]
                except ValueError:
                    raise ValueError("expected NAME=V1,V2,... or NAME=linspace(a,b,n) or "
                                     "NAME=geomspace(a,b,n)") from None
        except ValueError as exc:
            raise FitError(f"--sweep {item!r}: {exc}") from None
        if not all(math.isfinite(v) for v in values):
            raise FitError(f"--sweep {item!r}: values must be finite")
        grid[name] = values
    return grid


def grid_points(grid: dict[str, list[float]]) -> list[dict[str, float]]:
    """The cartesian product of the grid, first parameter slowest."""
    names = list(grid)
    return [dict(zip(names, combo)) for combo in itertools.product(*grid.values())]


def run_point(name: str, quick: bool, point: dict[str, float]) -> dict[str, Any]:
    """One sweep point: the protocol with ``point`` in its params, run and analysed."""
    from ..experiments.thesis import _jsonable
    from .curves import protocol_variant, run_variant

    t0 = time.perf_counter()
    run = run_variant(protocol_variant(name, dict(point), quick=quick))
    return {"params": point, "summary": _jsonable(run.summary),
            "wall_s": time.perf_counter() - t0, "variants": run.expansion.n_variants}


def _flatten(prefix: str, x: Any, out: dict[str, Any]) -> None:
    if isinstance(x, dict):
        for k, v in x.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        out[prefix] = x
    elif isinstance(x, bool):
        out[prefix] = int(x)


def run_sweep(name: str, grid: dict[str, list[float]], out_dir: str | Path,
              quick: bool = False, scheduler: str | None = None,
              local_cluster: int | None = None) -> dict[str, Any]:
    """Run the sweep (in process, or on Dask) and write its JSON and CSV; return the JSON."""
    points = grid_points(grid)
    for pt in points:  # every point must be a valid parameter set before anything runs
        try:
            HalfSarcomereParams().replace(**pt)
        except ParameterError as exc:
            raise FitError(f"--sweep point {pt}: {exc}") from None
    t0 = time.perf_counter()
    if scheduler or local_cluster:
        from .distributed import connect

        client, closer = connect(scheduler, local_cluster or 2)
        try:
            futures = [client.submit(run_point, name, quick, pt, pure=False) for pt in points]
            results = client.gather(futures)
        finally:
            closer()
        where = f"dask scheduler {scheduler}" if scheduler else \
            f"dask LocalCluster, {local_cluster} worker process(es)"
    else:
        results = [run_point(name, quick, pt) for pt in points]
        where = "in-process"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = {"experiment": name, "quick": quick, "grid": grid, "points": results,
            "evaluator": where, "wall_s": time.perf_counter() - t0}
    (out / f"{name}_sweep.json").write_text(json.dumps(data, indent=2) + "\n")
    rows = []
    for r in results:
        flat: dict[str, Any] = {}
        _flatten("", r["summary"], flat)
        rows.append({**r["params"], **flat})
    cols: list[str] = []
    for r in rows:
        cols += [c for c in r if c not in cols]
    with open(out / f"{name}_sweep.csv", "w", newline="") as h:
        w = csv.DictWriter(h, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    data["files"] = [str(out / f"{name}_sweep.json"), str(out / f"{name}_sweep.csv")]
    return data


def run_sweep_cli(args: Any) -> int:
    """``xbridge experiment NAME --sweep ... [--dask N | --scheduler ADDR]``."""
    from ..errors import UserError

    try:
        if not args.sweep:
            raise FitError("--dask and --scheduler run a parameter sweep: give --sweep "
                           "PARAM=VALUES")
        if args.dask is not None and args.scheduler:
            raise FitError("give --dask N or --scheduler ADDR, not both")
        if args.dask is not None and args.dask < 1:
            raise FitError(f"--dask {args.dask} must be >= 1")
        if args.name == "all" or args.name in ("workloop", "spindle", "workloop_mtu"):
            raise FitError(f"--sweep runs one protocol experiment, not {args.name!r}")
        grid = parse_sweep(args.sweep)
        data = run_sweep(args.name, grid, args.out, quick=args.quick,
                         scheduler=args.scheduler, local_cluster=args.dask)
    except FitError as exc:
        raise UserError(str(exc)) from None
    for r in data["points"]:
        pt = ", ".join(f"{k}={v:g}" for k, v in r["params"].items())
        print(f"{pt}: {r['variants']} variant(s) in {r['wall_s']:.1f} s")
    print(f"wrote {', '.join(data['files'])} ({len(data['points'])} point(s), "
          f"{data['evaluator']}, total {data['wall_s']:.1f} s)")
    return 0
