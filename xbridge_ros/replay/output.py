"""Writing a re-simulation: CSV (one row per tick, exact floats) or an MCAP recording
that can itself be replayed and verified (no ROS).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..core.platform_id import PLATFORM_KEY, fingerprint_json
from ..recording import (
    FLOAT64,
    FLOAT64_MULTI_ARRAY,
    Recording,
    RecordingError,
    RecordingWriter,
)
from ..recording.recorder import (
    METADATA_NAME,
    OUTPUT_TYPES,
)
from .load import ReplayError, RunInfo, _base_key
from .resimulate import ReplayResult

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


def output_path_kind(path: str | os.PathLike[str]) -> str:
    """``csv`` or ``mcap`` from the output name (``.csv``; anything else is MCAP/bag)."""
    return "csv" if Path(path).suffix.lower() == ".csv" else "mcap"
