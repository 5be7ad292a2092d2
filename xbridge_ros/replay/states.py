"""The recorded ``muscle_states`` / ``muscle_activity`` of a run, as series to verify.

muscle_node records its stamped outputs of all muscles as it publishes them
(sensor_msgs/JointState, metadata ``state_topics``; see
:mod:`xbridge_ros.recording.recorder`). A node of several muscles without
``per_muscle_topics`` publishes nothing else, and then they are what :func:`verify
<xbridge_ros.replay.verify>` compares (where the per-muscle topics are recorded, it
compares those, which hold the same values): per muscle ``<name>/force`` (``effort``),
``<name>/length_m`` (``position``: the fibre length, ``n_half_sarcomeres_in_series`` x
``hs_length`` x 1e-9, or fibre + tendon in mtu mode, computed from the re-simulated
outputs exactly as the node computes it), ``<name>/bound_fraction``, ``<name>/slack`` and,
with a spindle, ``<name>/spindle/ia_rate`` and ``<name>/spindle/ii_rate`` (entries of
``muscle_activity``). ``velocity`` (a difference of two published lengths) is not
compared: the lengths it is made of are.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

#: muscle_activity entry -> output key.
ACTIVITY_KEYS = {"bound_fraction": "bound_fraction", "slack": "slack",
                 "ia_rate": "spindle/ia_rate", "ii_rate": "spindle/ii_rate"}


class StateSeries:
    """One verified series: ``key``, the channel, the recorded ``(log time, value)``
    pairs, the re-simulated value per tick, and whether it is a flag (slack)."""

    __slots__ = ("is_bool", "key", "messages", "sim", "topic")

    def __init__(self, key: str, topic: str, messages: list[tuple[int, Any]],
                 sim: np.ndarray, is_bool: bool) -> None:
        self.key, self.topic, self.messages = key, topic, messages
        self.sim, self.is_bool = sim, is_bool


def _column(msgs: Sequence[tuple[int, Any]], attr: str, index: int) -> list[tuple[int, Any]]:
    out = []
    for t, m in msgs:
        values = getattr(m, attr)
        out.append((t, float(values[index]) if index < len(values) else float("nan")))
    return out


def state_series(messages: Mapping[str, list[tuple[int, Any]]], state_topics: Mapping[str, str],
                 muscles: Sequence[tuple[str, Any]], outputs: Mapping[str, np.ndarray]
                 ) -> list[StateSeries]:
    """The series of the recorded states (module docstring).

    Args:
        messages: the recording's messages by topic (decoded JointStates).
        state_topics: ``{"muscle_states": topic, "muscle_activity": topic}``.
        muscles: per muscle, in loop order, its output key prefix (``""`` for a node of
            one muscle, else ``<name>/``) and its DriverConfig.
        outputs: the re-simulated outputs by key (every muscle's).
    """
    out: list[StateSeries] = []
    states_topic = state_topics.get("muscle_states")
    states = messages.get(states_topic, []) if states_topic else []
    if states_topic and states_topic in messages:
        names = list(states[0][1].name) if states else []
        for prefix, cfg in muscles:
            j = _index(names, prefix)
            if j is None:
                continue
            if cfg.mode == "mtu":
                length = outputs[prefix + "fiber_length"] + outputs[prefix + "tendon_length"]
            else:
                length = outputs[prefix + "hs_length"] * (cfg.n_half_sarcomeres_in_series
                                                          * 1e-9)
            out.append(StateSeries(prefix + "length_m", states_topic,
                                   _column(states, "position", j), length, False))
            out.append(StateSeries(prefix + "force", states_topic,
                                   _column(states, "effort", j), outputs[prefix + "force"],
                                   False))
    act_topic = state_topics.get("muscle_activity")
    if act_topic and act_topic in messages:
        act = messages[act_topic]
        names = list(act[0][1].name) if act else []
        where = {n: k for k, n in enumerate(names)}
        for prefix, _cfg in muscles:
            label = prefix[:-1] if prefix else (names[0].rsplit("/", 1)[0] if names else "")
            for entry, key in ACTIVITY_KEYS.items():
                k = where.get(f"{label}/{entry}")
                if k is None or prefix + key not in outputs:
                    continue
                col = _column(act, "position", k)
                if key == "slack":
                    col = [(t, v != 0.0) for t, v in col]
                out.append(StateSeries(prefix + key, act_topic, col, outputs[prefix + key],
                                       key == "slack"))
    return out


def _index(names: list[str], prefix: str) -> int | None:
    """The entry of muscle ``i`` in ``muscle_states`` (by name; a node of one muscle names
    it after the node)."""
    if not prefix:
        return 0 if names else None
    name = prefix[:-1]
    if name in names:
        return names.index(name)
    return None
