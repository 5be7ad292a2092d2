"""Re-running a recording's muscle loop over its applied records (no ROS).

:func:`make_loop` builds the recorded :class:`~xbridge_ros.runtime.loop.MuscleLoop` in the
recorded start state; :func:`resimulate` feeds it the applied records and returns the
outputs of every tick (:class:`ReplayResult`); :func:`replay_file` is load, check and
re-simulate in one call. See :mod:`xbridge_ros.replay` for the rule.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..core.driver import MuscleDriver
from ..core.model import ModelInputError
from ..core.params import ParameterError
from ..recording import Recording
from ..recording.recorder import COMMAND_FIELDS
from ..runtime.loop import Muscle, MuscleLoop
from ..runtime.modes import is_plain_length_mode
from .load import ReplayError, RunInfo, applied_array, driver_command_names, load_run


@dataclass
class ReplayResult:
    """Per tick outputs of a re-simulation (arrays of length n_ticks)."""

    t_ns: np.ndarray
    """Log time of each tick (node clock), ns."""
    applied: np.ndarray
    """The applied records, shape (n_ticks, n_fields), fields as ``fields``."""
    fields: tuple[str, ...]
    force: np.ndarray
    """Force as published: N m^-2, or N where the tick's area is > 0."""
    force_stress: np.ndarray
    """Total force as stress, N m^-2."""
    force_active: np.ndarray
    """Cross-bridge force, N m^-2."""
    force_passive: np.ndarray
    """Passive force, N m^-2."""
    bound_fraction: np.ndarray
    """Fraction of heads bound."""
    f_overlap: np.ndarray
    """Filament overlap fraction."""
    slack: np.ndarray
    """Slack flag (bool)."""
    hs_length: np.ndarray
    """Half-sarcomere length, nm."""
    backend: str
    """The backend used."""
    steps: int
    """Model steps run."""
    published: np.ndarray
    """Per applied record, whether the tick's outputs were published after it (all, but
    for the earlier runs of steps of a tick split by stamped commands)."""
    outputs: dict[str, np.ndarray]
    """Published outputs per tick, keyed by output key (``force``, ``bound_fraction``,
    ``slack``, ``hs_length``, and the mode's ``fiber_length``, ``tendon_length`` (m),
    ``spindle/ia_rate``, ``spindle/ii_rate`` (spikes/s))."""

    @property
    def n_ticks(self) -> int:
        """Number of ticks replayed."""
        return len(self.t_ns)


def make_loop(info: RunInfo, backend: str | None = None) -> MuscleLoop:
    """The recorded muscle's :class:`MuscleLoop` in the recording's start state, on
    ``backend`` (default: the recorded one)."""
    cfg = info.driver_config
    want = backend or (info.backend if is_plain_length_mode(cfg) else cfg.backend)
    try:
        if info.muscles:
            loop = MuscleLoop([Muscle(m.name, MuscleDriver(
                m.driver_config.replace(backend=backend or m.driver_config.backend)))
                for m in info.muscles], info.dt_s)
        else:
            if want != cfg.backend:
                cfg = cfg.replace(backend=want)
            loop = MuscleLoop.single(MuscleDriver(cfg), None, info.dt_s)
    except (ParameterError, ModelInputError, ValueError) as exc:
        raise ReplayError(f"metadata driver_config_json: {exc}") from None
    if info.start_state is not None:
        try:
            loop.set_state(info.start_state, info.start_state_kind,
                           info.start_steps_since_reset)
        except (KeyError, ModelInputError, ValueError, TypeError) as exc:
            raise ReplayError(f"metadata start_state_json: {exc}") from None
    return loop


def _areas(info: RunInfo, applied: np.ndarray, idx: dict[str, int]) -> np.ndarray:
    if "cross_section_area_m2" in idx:
        return applied[:, idx["cross_section_area_m2"]]
    return np.full(len(applied), float(info.metadata.get("cross_section_area_m2", 0)))


def resimulate(info: RunInfo, t_ns: np.ndarray, applied: np.ndarray,
               backend: str | None = None) -> ReplayResult:
    """Run the recorded muscle's loop over the applied records (see the module docstring).

    Args:
        info: from :func:`run_info`.
        t_ns: log time of each record, ns.
        applied: records from :func:`applied_array`, shape (n_ticks, n_fields).
        backend: ``numpy``/``numba``; default the recorded backend (bit-identical).
    """
    loop = make_loop(info, backend)
    idx = {f: i for i, f in enumerate(info.applied_fields)}
    n_steps = applied[:, idx["n_steps"]].astype(np.int64)
    reset = applied[:, idx["reset_flag"]] != 0
    if info.muscles:
        commands = [{c: applied[:, idx[f]] for c, f in m.fields.items()} for m in info.muscles]
        areas = [applied[:, idx[f"{m.name}.cross_section_area_m2"]] for m in info.muscles]
        resets = [applied[:, idx[f"{m.name}.reset_flag"]] != 0 for m in info.muscles]
    else:
        commands = [{name: applied[:, idx[COMMAND_FIELDS[name]]]
                     for name in driver_command_names(info.driver_config)}]
        areas, resets = [_areas(info, applied, idx)], []
    try:
        per_muscle = loop.replay(n_steps, commands, reset, areas, resets)
    except ModelInputError as exc:
        k = exc.args[1]
        where = ("applied records from" if loop.state_kind == "half_sarcomere"
                 else "applied record at")
        raise ReplayError(f"{where} {t_ns[k]} ns: {exc.args[0]}") from None
    out = per_muscle[0]
    outputs = {}
    for m, o in zip(loop.muscles, per_muscle):
        for k in m.output_keys:
            key = f"{m.name}/{k}" if m.name else k
            if key in info.output_topics or info.state_topics:
                outputs[key] = o[k]
    return ReplayResult(
        t_ns=t_ns, applied=applied, fields=info.applied_fields, force=out["force"],
        force_stress=out["force_stress"], force_active=out["force_active"],
        force_passive=out["force_passive"], bound_fraction=out["bound_fraction"],
        f_overlap=out["f_overlap"], slack=out["slack"], hs_length=out["hs_length"],
        backend=loop.backend, steps=int(n_steps.sum()), outputs=outputs,
        published=(applied[:, idx["published"]] != 0 if "published" in idx
                   else np.ones(len(applied), dtype=bool)))


def replay_file(path: str | os.PathLike[str], *, verify_outputs: bool = False,
                allow_truncated: bool = False, backend: str | None = None
                ) -> tuple[Recording, RunInfo, ReplayResult]:
    """Load, check and re-simulate a recording (see :func:`load_run`, :func:`resimulate`)."""
    rec, info = load_run(path, need_outputs=verify_outputs, allow_truncated=allow_truncated)
    t, a = applied_array(rec, info)
    if len(t) == 0:
        raise ReplayError(f"{rec.path} has no applied ticks to replay")
    return rec, info, resimulate(info, t, a, backend)
