"""Comparing a re-simulation with the recorded outputs, tick by tick (no ROS).

:func:`verify` gives one :class:`Deviation` per recorded output (largest deviation,
ticks that are not bit-identical, the output's range); :mod:`.verdict` says what they
mean on this platform; :func:`format_deviations` prints them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..recording import Recording
from ..runtime.modes import BASE_OUTPUTS
from .load import ReplayError, RunInfo, _base_key
from .resimulate import ReplayResult, _areas

#: Outputs compared by :func:`verify` in every mode (plus the mode's others in the recording).
VERIFIED_OUTPUTS = BASE_OUTPUTS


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


def _muscle_areas(info: RunInfo, result: ReplayResult, idx: dict[str, int],
                  prefix: str) -> np.ndarray:
    """The cross-section area per tick, m^2, of the muscle of output prefix ``prefix``
    (``""``: the only one; ``<name>/``: its ``<name>.cross_section_area_m2`` field);
    ``idx``: the applied fields' columns."""
    field = f"{prefix[:-1]}.cross_section_area_m2"
    if prefix and field in idx:
        return result.applied[:, idx[field]]
    return _areas(info, result.applied, idx)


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
        idx = {f: i for i, f in enumerate(result.fields)}
        areas = {prefix: _muscle_areas(info, result, idx, prefix) for prefix, _ in muscles}
        series += [(s.key, s.topic, s.messages, s.sim, s.is_bool) for s in state_series(
            rec.messages, info.state_topics, muscles, result.outputs, areas)]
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
