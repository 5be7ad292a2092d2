"""Offline replay of a recorded closed-loop hopping run (ROS-free).

A recording written by ``body_node`` (``record_path``) holds one row per loop step on
``/hopping/loop_row`` (the columns of :data:`xbridge_ros.body.loop.RECORD_FIELDS`) and,
as metadata ``hopping``, the loop configuration, the muscle and the body model. The
replay runs the same loop offline (:func:`xbridge_ros.body.loop.run_offline`) and
compares every column of every step; in lockstep they agree bit for bit.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..core.params import HalfSarcomereParams
from .loop import RECORD_FIELDS, LoopConfig, Perturbation, run_offline
from .muscles import HopperMuscle
from .reflex import ReflexParams

__all__ = ["ROW_TOPIC", "load_hopping_recording", "replay_hopping"]

ROW_TOPIC = "/hopping/loop_row"


class HoppingReplayError(ValueError):
    """The recording is not a hopping run or does not reproduce."""


def load_hopping_recording(path: str | Path) -> dict[str, Any]:
    """Read a hopping recording: ``rows`` (dict of arrays), ``times_ns``, ``config``
    (:class:`LoopConfig`), ``muscle`` (:class:`HopperMuscle`), ``model_path``."""
    from ..recording import read_recording

    rec = read_recording(path)
    meta = rec.metadata.get("hopping")
    if meta is None or ROW_TOPIC not in rec.types:
        raise HoppingReplayError(f"{path} is not a hopping recording (no 'hopping' metadata "
                                 f"or {ROW_TOPIC} channel)")
    fields = tuple(meta["row_fields"].split(","))
    if fields != RECORD_FIELDS:
        raise HoppingReplayError(f"{path}: row fields {fields} differ from this version's "
                                 f"{RECORD_FIELDS}")
    arr = rec.values(ROW_TOPIC)
    rows = {name: arr[:, i].copy() for i, name in enumerate(RECORD_FIELDS)}
    c = json.loads(meta["loop_config"])
    cfg = LoopConfig(loop_dt_s=c["loop_dt_s"], duration_s=c["duration_s"],
                     initial_height_m=c["initial_height_m"],
                     reflex=ReflexParams.from_dict(c["reflex"]),
                     perturbation=Perturbation(**c["perturbation"]))
    muscle = HopperMuscle(hs_params=HalfSarcomereParams.from_json(meta["hs_params"]),
                          source=meta.get("muscle_file", ""), **json.loads(meta["muscle"]))
    return {"rows": rows, "times_ns": rec.times_ns(ROW_TOPIC), "config": cfg,
            "muscle": muscle, "model_path": meta["model_path"], "recording": rec}


def replay_hopping(path: str | Path) -> dict[str, Any]:
    """Re-run a recorded hopping run offline and compare it step by step.

    Returns ``n_steps`` (recorded), ``max_abs_diff`` per column, ``identical`` (every
    column of every recorded step equal bit for bit) and ``offline`` (the offline record,
    cut to the recorded length).
    """
    r = load_hopping_recording(path)
    n = len(r["rows"]["time_s"])
    cfg = r["config"].replace(duration_s=max(n, 1) * r["config"].loop_dt_s)
    off = run_offline(cfg, "crossbridge", r["muscle"], r["model_path"])["record"]
    diffs = {}
    identical = True
    for name in RECORD_FIELDS:
        a, b = r["rows"][name], off[name][:n]
        if len(b) != n:
            raise HoppingReplayError(f"offline run has {len(b)} steps, recording {n}")
        d = float(np.max(np.abs(a - b))) if n else 0.0
        diffs[name] = d
        identical = identical and bool(np.array_equal(a, b))
    return {"n_steps": n, "max_abs_diff": diffs, "identical": identical,
            "offline": {k: v[:n] for k, v in off.items()}, "recorded": r["rows"]}
