"""Reading a recording for a replay: its ``xbridge`` metadata checked (:func:`run_info`,
:class:`RunInfo`), its channels (:func:`load_run`) and its applied records
(:func:`applied_array`); :class:`ReplayError` for anything unusable (no ROS).

Recordings of older format versions read as they ran (a parameter set without the later
slack settings gets them off). Times ns, lengths nm.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .. import __version__
from ..core.driver import DriverConfig
from ..core.params import HalfSarcomereParams, ParameterError
from ..recording import (
    FLOAT64,
    FLOAT64_MULTI_ARRAY,
    Recording,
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
from ..runtime.modes import BASE_OUTPUTS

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
