"""Offline re-simulation of a muscle_node recording, and verification against it (no ROS).

:func:`load_run` reads a recording made by :mod:`xbridge_ros.recording.recorder` and checks it;
:func:`resimulate` runs the model over its applied channel; :func:`verify` compares the
re-simulated outputs with the recorded ones; :func:`write_csv` / :func:`write_mcap` save the
result. ``xbridge replay`` (:mod:`xbridge_ros.cli.replay`) is the command-line front end.

Re-simulation: a :class:`~xbridge_ros.core.driver.MuscleDriver` built from the recorded
driver configuration (metadata ``driver_config_json``: mode, activation path, tendon, spindle,
backend; a recording of the first format version, without it, is a length-mode run of the
recorded parameter set) starts from the recorded start state (the rest state, or the state
when ``~/record`` started mid-run). For every applied record (tick) the driver is reset if
``reset_flag`` is 1, then runs ``n_steps`` steps of ``dt_s`` with the record's commands (the
applied fields of the mode's commands); the outputs of the tick's last step, as the node
publishes them (:func:`~xbridge_ros.recording.recorder.published_outputs`), are the tick's
outputs. In length mode with direct activation and no spindle the driver is bit-identical
to a bare :class:`~xbridge_ros.core.model.HalfSarcomere`, and the replay uses that instead
(fast path, below): a model with the recorded parameter
set, initial length and backend starts from the recorded start state (the rest state, or the
state when ``~/record`` started mid-run). For every applied record (tick) the model is reset if
``reset_flag`` is 1, then runs ``n_steps`` steps of ``dt_s`` with the record's ``f_act`` and
``cmd_length_nm``; the outputs of the tick's last step are the tick's outputs (``force`` scaled
by the record's ``cross_section_area_m2`` when > 0, as the node publishes it). Consecutive
ticks are expanded into per-step arrays and run in one :meth:`HalfSarcomere.run` call (one
compiled loop with the numba backend), which gives exactly the floats of stepping one at a
time, so a recording reproduces bit for bit on the backend it was made with.

Times are integer ns of the recording's log times (node clock); lengths nm; force N m^-2, or
N where the area is > 0.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..core.driver import DriverConfig, MuscleDriver
from ..core.model import ModelInputError
from ..core.params import HalfSarcomereParams, ParameterError
from ..core.platform_id import PLATFORM_KEY, fingerprint_json
from ..recording import (
    FLOAT64,
    FLOAT64_MULTI_ARRAY,
    Recording,
    RecordingError,
    RecordingWriter,
    read_recording,
    require_channels,
)
from ..recording.recorder import (
    APPLIED_FIELDS,
    COMMAND_FIELDS,
    FORMAT,
    METADATA_NAME,
    OUTPUT_TYPES,
    STATE_TYPES,
    state_from_json,
)
from ..runtime.loop import Muscle, MuscleLoop
from ..runtime.modes import BASE_OUTPUTS, is_plain_length_mode

#: Outputs compared by :func:`verify` in every mode (plus the mode's others in the recording).
VERIFIED_OUTPUTS = BASE_OUTPUTS
_REQUIRED_FIELDS = ("first_step", "n_steps", "reset_flag")


def driver_command_names(cfg: DriverConfig) -> tuple[str, ...]:
    """The MuscleDriver command names of a configuration (without building the driver)."""
    names = ("activation" if cfg.activation == "direct" else "calcium_M",
             {"length": "length_cmd_nm", "mtu": "mtu_length_m", "force": "force_cmd"}[cfg.mode])
    return names + (("gamma_dynamic", "gamma_static") if cfg.spindle else ())



class ReplayError(Exception):
    """A recording cannot be replayed; ``str(err)`` is a one-line explanation."""


@dataclass
class RunInfo:
    """What the ``xbridge`` metadata record of a recording says (units in the names)."""

    params: HalfSarcomereParams
    dt_s: float
    backend: str
    initial_length_nm: float
    initial_activation: float
    applied_topic: str
    applied_fields: tuple[str, ...]
    command_topics: dict[str, str]
    output_topics: dict[str, str]
    start_state: dict | None
    start_steps_since_reset: int
    package_version: str
    metadata: dict[str, str]
    driver_config: DriverConfig
    """The driver configuration (for first-version recordings: length mode, direct)."""
    start_state_kind: str
    """``driver`` (a MuscleDriver state), ``half_sarcomere`` or ``muscle_set``."""
    muscles: tuple = ()
    """For a recording of several muscles, its :class:`RecordedMuscle` s (loop order)."""
    output_keys: tuple[str, ...] = ()
    """The recorded output keys (channel keys of ``output_topics``), in a fixed order."""
    state_topics: dict[str, str] = field(default_factory=dict)
    """``muscle_states`` / ``muscle_activity`` -> the recorded channel (metadata
    ``state_topics``; empty in recordings made before they were recorded)."""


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


def _meta_float(meta: dict[str, str], key: str) -> float:
    try:
        value = float(meta[key])
    except KeyError:
        raise ReplayError(f"metadata {METADATA_NAME!r} lacks {key!r}") from None
    except ValueError:
        raise ReplayError(f"metadata {key}={meta[key]!r} is not a number") from None
    if not math.isfinite(value):
        raise ReplayError(f"metadata {key}={meta[key]!r} is not finite")
    return value


#: The slack settings added to the model after the first recordings were made; a recorded
#: parameter set without one ran without it (no force tolerance, no unloaded rule, slack
#: at any step).
_LEGACY_SLACK = HalfSarcomereParams.slack_rules_off()


def _legacy_slack(data: object) -> object:
    """``data`` (recorded JSON) with every half-sarcomere parameter set that lacks the
    slack settings of :data:`_LEGACY_SLACK` given them off, so that a recording made
    before they existed replays as it ran (nested sets too: the spindle's fibres)."""
    if isinstance(data, dict):
        out = {k: _legacy_slack(v) for k, v in data.items()}
        if "dx_nm" in out and "x_min_nm" in out:
            for key, value in _LEGACY_SLACK.items():
                out.setdefault(key, value)
        return out
    if isinstance(data, list):
        return [_legacy_slack(v) for v in data]
    return data


def _meta_json(meta: dict[str, str], key: str, default: object = ...) -> object:
    if key not in meta:
        if default is not ...:
            return default
        raise ReplayError(f"metadata {METADATA_NAME!r} lacks {key!r}")
    try:
        return json.loads(meta[key])
    except json.JSONDecodeError as exc:
        raise ReplayError(f"metadata {key!r} is not valid JSON: {exc}") from None


def run_info(rec: Recording) -> RunInfo:
    """The replay information of ``rec``; raises ReplayError if it is not an xbridge recording."""
    meta = rec.metadata.get(METADATA_NAME)
    if meta is None:
        raise ReplayError(
            f"{rec.path} is not an xbridge recording (no {METADATA_NAME!r} metadata record; "
            "record it with muscle_node record_path or ~/record)")
    if meta.get("format") != FORMAT:
        raise ReplayError(f"{rec.path}: unsupported recording format {meta.get('format')!r} "
                          f"(this xbridge_ros {__version__} reads {FORMAT})")
    try:
        params = HalfSarcomereParams.from_dict(_legacy_slack(json.loads(meta["params_json"])))
    except KeyError:
        raise ReplayError(f"metadata {METADATA_NAME!r} lacks 'params_json'") from None
    except (ParameterError, ValueError, TypeError, AttributeError) as exc:
        raise ReplayError(f"metadata params_json: {exc}") from None
    fields = _meta_json(meta, "applied_fields")
    if not (isinstance(fields, list) and all(isinstance(f, str) for f in fields)):
        raise ReplayError("metadata applied_fields must be a JSON list of names")
    if "driver_config_json" in meta:
        cfg_data = _legacy_slack(_meta_json(meta, "driver_config_json"))
        try:
            if not isinstance(cfg_data, dict):
                raise ParameterError("not a JSON object")
            cfg = DriverConfig.from_dict(cfg_data)
        except (ParameterError, TypeError, ValueError) as exc:
            raise ReplayError(f"metadata driver_config_json: {exc}") from None
        kind = meta.get("start_state_kind", "driver")
    else:  # first format version: length mode, direct activation
        try:
            cfg = DriverConfig(hs_params=params,
                               initial_hs_length_nm=_meta_float(meta, "initial_length_nm"),
                               backend=meta.get("backend", "numpy"))
        except ParameterError as exc:
            raise ReplayError(f"metadata: {exc}") from None
        kind = "half_sarcomere"
    need = _REQUIRED_FIELDS + tuple(COMMAND_FIELDS[c] for c in driver_command_names(cfg))
    missing = [f for f in need if f not in fields]
    if missing:
        raise ReplayError(f"applied records lack field(s) {', '.join(missing)}")
    muscles = _muscles(meta, fields) if "muscles_json" in meta else ()
    allowed = set(APPLIED_FIELDS) | {f for m in muscles for f in m.fields.values()} \
        | {f"{m.name}.{x}" for m in muscles for x in ("reset_flag", "cross_section_area_m2")}
    unknown = [f for f in fields if f not in allowed]
    if unknown:
        raise ReplayError(f"applied field(s) {', '.join(unknown)} are not supported by this "
                          f"xbridge_ros {__version__} (recorded by "
                          f"{meta.get('package_version', '?')})")
    commands = _meta_json(meta, "command_topics")
    outputs = _meta_json(meta, "output_topics")
    states = _meta_json(meta, "state_topics") if "state_topics" in meta else {}
    if not (isinstance(states, dict) and all(isinstance(v, str) for v in states.values())):
        raise ReplayError("metadata state_topics must map names to topics")
    base = tuple(f"{m.name}/{k}" for m in muscles for k in BASE_OUTPUTS) if muscles \
        else BASE_OUTPUTS
    if muscles and states and not outputs:  # no per-muscle topics: verified from states
        base = ()
    for name, value, keys in (("command_topics", commands, ()),
                              ("output_topics", outputs, base)):
        if not (isinstance(value, dict) and set(keys) <= set(value)):
            raise ReplayError(f"metadata {name} must name the topics {', '.join(keys)}")
    bad = [k for k in outputs if _base_key(k, muscles) not in OUTPUT_TYPES]
    if bad:
        raise ReplayError(f"output topic(s) {', '.join(bad)} are not supported by this "
                          f"xbridge_ros {__version__}")
    state = None
    if "start_state_json" in meta:
        try:
            state = state_from_json(meta["start_state_json"])
        except (ValueError, TypeError, KeyError) as exc:
            raise ReplayError(f"metadata start_state_json: {exc}") from None
    return RunInfo(
        params=params, dt_s=_meta_float(meta, "dt_s"), backend=meta.get("backend", "numpy"),
        initial_length_nm=_meta_float(meta, "initial_length_nm"),
        initial_activation=_meta_float(meta, "initial_activation"),
        applied_topic=meta.get("applied_topic", ""), applied_fields=tuple(fields),
        command_topics=dict(commands), output_topics=dict(outputs), start_state=state,
        start_steps_since_reset=int(meta.get("start_steps_since_reset", "0")),
        package_version=meta.get("package_version", ""), metadata=dict(meta),
        driver_config=cfg, start_state_kind=kind, muscles=muscles,
        output_keys=_output_keys(outputs, muscles), state_topics=dict(states))


@dataclass(frozen=True)
class RecordedMuscle:
    """One muscle of a recording of several (metadata ``muscles_json``)."""

    name: str
    driver_config: DriverConfig
    fields: dict[str, str]
    """MuscleDriver command name -> its applied field (``<name>.<field>``)."""


def _muscles(meta: dict[str, str], fields: list[str]) -> tuple[RecordedMuscle, ...]:
    data = _meta_json(meta, "muscles_json")
    if not (isinstance(data, list) and data):
        raise ReplayError("metadata muscles_json must be a non-empty JSON list")
    out = []
    for m in data:
        try:
            name = str(m["name"])
            cfg = DriverConfig.from_dict(_legacy_slack(m["driver_config"]))
            commands = [str(c) for c in m["commands"]]
        except (KeyError, TypeError, ValueError, ParameterError) as exc:
            raise ReplayError(f"metadata muscles_json: {exc!r}") from None
        f = {c: f"{name}.{COMMAND_FIELDS[c]}" for c in commands if c in COMMAND_FIELDS}
        need = [x for x in (*f.values(), f"{name}.reset_flag", f"{name}.cross_section_area_m2")
                if x not in fields]
        if need:
            raise ReplayError(f"applied records lack field(s) {', '.join(need)}")
        out.append(RecordedMuscle(name, cfg, f))
    return tuple(out)


def _base_key(key: str, muscles: Sequence[RecordedMuscle]) -> str:
    """``force`` of the channel key ``force`` and, in a recording of several muscles, of
    ``<muscle>/force``."""
    if muscles and "/" in key and key.split("/", 1)[0] in {m.name for m in muscles}:
        return key.split("/", 1)[1]
    return key


def _output_keys(outputs: dict[str, str], muscles: Sequence[RecordedMuscle]
                 ) -> tuple[str, ...]:
    """The recorded output keys in a fixed order: one muscle in :data:`OUTPUT_TYPES`
    order; several muscle by muscle, each in that order."""
    if not muscles:
        return tuple(k for k in OUTPUT_TYPES if k in outputs)
    return tuple(f"{m.name}/{k}" for m in muscles for k in OUTPUT_TYPES
                 if f"{m.name}/{k}" in outputs)


def load_run(path: str | os.PathLike[str], *, need_outputs: bool = False,
             allow_truncated: bool = False) -> tuple[Recording, RunInfo]:
    """Read and check a recording for replay.

    Args:
        path: ``.mcap`` file or bag directory.
        need_outputs: also require the output channels (for :func:`verify`).
        allow_truncated: accept a file without its MCAP footer (writer killed): the
            complete chunks are used.

    Raises:
        RecordingError: the file is missing, not MCAP, corrupt, a channel has an unexpected
            type, or a log time goes backwards.
        ReplayError: not an xbridge recording, channels missing, bad applied records, or
            truncated without ``allow_truncated``.
    """
    rec = read_recording(path)
    info = run_info(rec)
    required = {info.applied_topic: FLOAT64_MULTI_ARRAY}
    outputs = {name: OUTPUT_TYPES[_base_key(k, info.muscles)]
               for k, name in info.output_topics.items()}
    commands = {name: FLOAT64 for name in info.command_topics.values()}
    if need_outputs:
        required.update(outputs)
        required.update({name: STATE_TYPES[k] for k, name in info.state_topics.items()
                         if k in STATE_TYPES})
    require_channels(rec, required)
    present = {t: m for t, m in (outputs | commands).items() if t in rec.types}
    require_channels(rec, present)  # wrong types are errors even where not needed
    if rec.truncated and not allow_truncated:
        n = len(rec.messages[info.applied_topic])
        raise ReplayError(
            f"{rec.path} is truncated (no MCAP footer: the recorder was killed?); "
            f"pass --allow-truncated to use the {n} ticks of its complete chunks")
    return rec, info


def applied_array(rec: Recording, info: RunInfo) -> tuple[np.ndarray, np.ndarray]:
    """(log times ns, applied records as an (n_ticks, n_fields) array), checked.

    Raises ReplayError if a record has too few fields, a count is not a whole number, or
    the step indices are not contiguous between resets.
    """
    msgs = rec.messages[info.applied_topic]
    nf = len(info.applied_fields)
    t = np.fromiter((m[0] for m in msgs), dtype=np.int64, count=len(msgs))
    a = np.empty((len(msgs), nf))
    for i, (tn, v) in enumerate(msgs):
        if len(v) < nf:
            raise ReplayError(f"applied record at {tn} ns has {len(v)} fields, "
                              f"the metadata lists {nf}")
        a[i] = v[:nf]
    idx = {f: i for i, f in enumerate(info.applied_fields)}
    first, n, reset = a[:, idx["first_step"]], a[:, idx["n_steps"]], a[:, idx["reset_flag"]]
    for name, col in (("first_step", first), ("n_steps", n)):
        bad = ~((col >= 0) & (col == np.floor(col)))
        if np.any(bad):
            k = int(np.argmax(bad))
            raise ReplayError(f"applied record at {t[k]} ns: {name}={col[k]!r} is not a "
                              "whole number >= 0")
    bad = ~np.isin(reset, (0.0, 1.0))
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ReplayError(f"applied record at {t[k]} ns: reset_flag={reset[k]!r}")
    expect = np.empty_like(first)
    if len(first):
        expect[0] = 0.0 if reset[0] else float(info.start_steps_since_reset)
        expect[1:] = np.where(reset[1:] != 0, 0.0, first[:-1] + n[:-1])
    bad = first != expect
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ReplayError(f"applied record at {t[k]} ns starts at step {int(first[k])}, "
                          f"expected {int(expect[k])} (records missing or out of order)")
    return t, a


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


@dataclass
class Deviation:
    """Largest deviation of one output between re-simulation and recording."""

    output: str
    compared: int
    """Ticks compared."""
    max_abs: float
    """Largest absolute difference (unit of the output; for slack: mismatches)."""
    mismatches: int
    """Ticks whose values are not bit-identical."""
    scale: float = math.nan
    """Range (max - min) of the recorded output over the compared ticks, its unit; NaN
    for a flag (slack). Cross-platform tolerances are relative to it
    (:mod:`xbridge_ros.replay.verdict`)."""


def verify(rec: Recording, info: RunInfo, result: ReplayResult) -> tuple[list[Deviation], str]:
    """Compare re-simulated and recorded outputs.

    Returns the per-output deviations and a note ("" or why fewer ticks were compared).
    Raises ReplayError if the recorded outputs cannot be matched to the ticks (count or log
    times differ beyond a truncated tail).
    """
    devs, note = [], ""
    pub = result.published
    t_pub = result.t_ns[pub]
    n_ticks = len(t_pub)
    series = [(key, info.output_topics[key], rec.messages[info.output_topics[key]],
               result.outputs[key], _base_key(key, info.muscles) == "slack")
              for key in info.output_keys]
    if info.state_topics and not info.output_keys:
        # no per-muscle topics (several muscles without per_muscle_topics): the recorded
        # muscle_states / muscle_activity are what the node published
        from .states import state_series

        muscles = ([(f"{m.name}/", m.driver_config) for m in info.muscles] if info.muscles
                   else [("", info.driver_config)])
        series += [(s.key, s.topic, s.messages, s.sim, s.is_bool) for s in state_series(
            rec.messages, info.state_topics, muscles, result.outputs)]
    for key, topic, msgs, sim_all, is_bool in series:
        n = min(len(msgs), n_ticks)
        if len(msgs) != n_ticks:
            if not rec.truncated or abs(len(msgs) - n_ticks) > 1:
                raise ReplayError(f"{topic!r} has {len(msgs)} messages for "
                                  f"{n_ticks} applied ticks")
            note = f"truncated recording: compared the {n} ticks with all outputs"
        times = np.fromiter((m[0] for m in msgs[:n]), dtype=np.int64, count=n)
        if not np.array_equal(times, t_pub[:n]):
            k = int(np.argmax(times != t_pub[:n]))
            raise ReplayError(f"{topic!r} message {k} is logged at {times[k]} ns, its tick "
                              f"at {t_pub[k]} ns")
        sim = sim_all[pub][:n]
        if is_bool:
            got = np.fromiter((bool(m[1]) for m in msgs[:n]), dtype=bool, count=n)
            diff = sim != got
            devs.append(Deviation(key, n, float(np.count_nonzero(diff)),
                                  int(np.count_nonzero(diff))))
            continue
        got = np.fromiter((m[1] for m in msgs[:n]), dtype=np.float64, count=n)
        same = (sim.view(np.int64) == got.view(np.int64))
        with np.errstate(invalid="ignore"):
            absdev = np.abs(sim - got)
        worst = float(np.nanmax(np.where(same, 0.0, absdev), initial=0.0))
        if not np.all(same) and worst == 0.0:  # -0.0 vs 0.0 or NaN payloads
            worst = math.nan
        finite = got[np.isfinite(got)]
        scale = float(finite.max() - finite.min()) if finite.size else 0.0
        devs.append(Deviation(key, n, worst, int(np.count_nonzero(~same)), scale))
    return devs, note


CSV_COLUMNS = ("t_ns", "first_step", "n_steps", "f_act", "cmd_length_nm", "reset_flag",
               "cross_section_area_m2", "force", "force_stress_N_per_m2",
               "force_active_N_per_m2", "force_passive_N_per_m2", "bound_fraction",
               "f_overlap", "slack", "hs_length_nm")


#: Extra CSV columns of the mode's outputs: output key -> column name.
CSV_EXTRA_OUTPUTS = {"fiber_length": "fiber_length_m", "tendon_length": "tendon_length_m",
                     "spindle/ia_rate": "ia_rate_spikes_per_s",
                     "spindle/ii_rate": "ii_rate_spikes_per_s"}


def write_csv(path: str | os.PathLike[str], result: ReplayResult) -> None:
    """One row per tick (:data:`CSV_COLUMNS`, then the recording's further applied fields
    and the mode's further outputs, :data:`CSV_EXTRA_OUTPUTS`; floats with 17 significant
    digits: exact).

    ``force`` is as published (N m^-2, or N where ``cross_section_area_m2`` > 0; the tendon
    force in N in mtu mode).
    """
    idx = {f: i for i, f in enumerate(result.fields)}
    a = result.applied

    def col(name: str) -> np.ndarray:
        return a[:, idx[name]] if name in idx else np.zeros(result.n_ticks)

    cols = [result.t_ns.astype(object), col("first_step").astype(np.int64).astype(object),
            col("n_steps").astype(np.int64).astype(object), col("f_act"),
            col("cmd_length_nm"), col("reset_flag").astype(np.int64).astype(object),
            col("cross_section_area_m2"), result.force, result.force_stress,
            result.force_active, result.force_passive, result.bound_fraction,
            result.f_overlap, result.slack.astype(np.int64).astype(object), result.hs_length]
    names = list(CSV_COLUMNS)
    for f in result.fields:
        if f not in CSV_COLUMNS:
            names.append(f)
            cols.append(col(f))
    for key, name in CSV_EXTRA_OUTPUTS.items():
        if key in result.outputs:
            names.append(name)
            cols.append(result.outputs[key])
    for key, values in result.outputs.items():  # several muscles: <muscle>.<output>
        if key not in CSV_EXTRA_OUTPUTS and key not in ("force", "bound_fraction", "slack",
                                                        "hs_length"):
            names.append(key.replace("/", ".", 1))
            cols.append(values.astype(np.int64).astype(object) if values.dtype == bool
                        else values)
    try:
        with open(path, "w", encoding="utf-8") as fp:
            fp.write(",".join(names) + "\n")
            for row in zip(*cols, strict=True):
                fp.write(",".join(repr(float(v)) if isinstance(v, float) else str(v)
                                  for v in row) + "\n")
    except OSError as exc:
        raise ReplayError(f"cannot write {path}: {exc.strerror}") from None


def write_mcap(path: str | os.PathLike[str], rec: Recording, info: RunInfo,
               result: ReplayResult) -> None:
    """A recording like the input with the re-simulated outputs (and the input's commands,
    applied records and ``xbridge`` metadata, so it can itself be replayed and verified)."""
    meta = dict(info.metadata)
    meta["replayed_from"] = str(rec.path)
    meta["replay_backend"] = result.backend
    meta[PLATFORM_KEY] = fingerprint_json(result.backend)  # the outputs were computed here
    applied = info.applied_topic
    topics = {name: FLOAT64 for name in info.command_topics.values()}
    out_keys = info.output_keys
    topics.update({info.output_topics[k]: OUTPUT_TYPES[_base_key(k, info.muscles)]
                   for k in out_keys})
    topics[applied] = FLOAT64_MULTI_ARRAY
    qos = {t: rec.channel_metadata.get(t, {}).get("offered_qos_profiles") for t in topics}
    try:
        w = RecordingWriter(path, None, metadata={METADATA_NAME: meta}, overwrite=True)
    except RecordingError as exc:
        raise ReplayError(str(exc)) from None
    with w:
        for topic, msg_type in topics.items():
            w.add_topic(topic, msg_type, _parse_qos(qos[topic]))
        events: list[tuple[int, int, str, object]] = []
        for topic in info.command_topics.values():
            events += [(t, 0, topic, v) for t, v in rec.messages.get(topic, [])]
        for i in range(result.n_ticks):
            t = int(result.t_ns[i])
            events.append((t, 1, applied, tuple(result.applied[i])))
            if result.published[i]:
                events.append((t, 2, "", i))
        events.sort(key=lambda e: (e[0], e[1]))
        for t, kind, topic, v in events:
            if kind == 2:
                i = v
                w.write_many(t, tuple(
                    (info.output_topics[k], bool(result.outputs[k][i])
                     if _base_key(k, info.muscles) == "slack"
                     else float(result.outputs[k][i])) for k in out_keys))
            else:
                w.write(topic, t, v)


def _parse_qos(text: str | None) -> list | None:
    """The offered_qos_profiles YAML of a channel as profile dicts (None: default)."""
    if not text:
        return None
    try:
        import yaml
        data = yaml.safe_load(text)
    except Exception:  # unreadable: fall back to the default profile
        return None
    return data if isinstance(data, list) and all(isinstance(d, dict) for d in data) else None


def replay_file(path: str | os.PathLike[str], *, verify_outputs: bool = False,
                allow_truncated: bool = False, backend: str | None = None
                ) -> tuple[Recording, RunInfo, ReplayResult]:
    """Load, check and re-simulate a recording (see :func:`load_run`, :func:`resimulate`)."""
    rec, info = load_run(path, need_outputs=verify_outputs, allow_truncated=allow_truncated)
    t, a = applied_array(rec, info)
    if len(t) == 0:
        raise ReplayError(f"{rec.path} has no applied ticks to replay")
    return rec, info, resimulate(info, t, a, backend)


def format_deviations(devs: Sequence[Deviation]) -> list[str]:
    """One line per output: largest deviation and count of differing ticks."""
    units = {"force": "(published unit)", "bound_fraction": "", "hs_length": "nm",
             "slack": "mismatching ticks", "fiber_length": "m", "tendon_length": "m",
             "spindle/ia_rate": "spikes/s", "spindle/ii_rate": "spikes/s",
             "length_m": "m"}
    lines = []
    for d in devs:
        state = "bit-identical" if d.mismatches == 0 else f"{d.mismatches} ticks differ"
        unit = units.get(d.output, units.get(d.output.split("/", 1)[-1], ""))
        lines.append(f"  {d.output:15s} max |deviation| {d.max_abs:.3g} {unit} "
                     f"over {d.compared} ticks: {state}")
    return lines


def output_path_kind(path: str | os.PathLike[str]) -> str:
    """``csv`` or ``mcap`` from the output name (``.csv``; anything else is MCAP/bag)."""
    return "csv" if Path(path).suffix.lower() == ".csv" else "mcap"
