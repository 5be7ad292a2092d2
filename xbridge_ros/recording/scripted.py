"""A muscle_node recording made without ROS: the same muscle loop on a scripted clock.

:func:`record_scripted_run` is what tests and benchmarks use to make recordings of known
content: it runs a :class:`~xbridge_ros.runtime.loop.MuscleLoop` (the object muscle_node
ticks) on a sim-time-like clock and records through the node's
:class:`~xbridge_ros.recording.recorder.McapRecorder`.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .. import __version__
from ..core.driver import DriverConfig, MuscleDriver
from ..core.model import resolve_backend
from ..core.params import HalfSarcomereParams, preset
from ..runtime.commands import CommandSet, CommandSpec
from ..runtime.loop import MuscleLoop
from .recorder import McapRecorder, run_metadata


def record_scripted_run(path: str | Path, commands: Iterable[tuple[float, float]], *,
                        dt_s: float = 0.001, tick_ns: int = 1_000_000,
                        params: HalfSarcomereParams | str = "thesis",
                        initial_length_nm: float = 1160.0, backend: str = "auto",
                        area_m2: float = 0.0, start_ns: int = 1_000_000_000,
                        resets: frozenset[int] = frozenset(), prefix: str = "") -> Path:
    """Record the run muscle_node would make under sim time, length mode (no ROS).

    Args:
        path: output ``.mcap``.
        commands: per tick ``(f_act, cmd_length_nm)`` (fraction, nm), an (n_ticks, 2) array
            or sequence; tick k happens at ``start_ns + (k + 1) * tick_ns`` (ns) and runs
            the steps the loop's scheduler finds due; a command that changes is received
            half a tick before its tick.
        dt_s: model step, s.
        tick_ns: clock advance per tick, ns.
        params: parameter set or preset name.
        initial_length_nm: start / reset length, nm.
        backend: model backend.
        area_m2: cross-section area, m^2 (0 = force as stress).
        start_ns: clock time of the anchoring tick, ns.
        resets: tick indices before which the muscle is reset (like ``~/reset``).
        prefix: namespace of the topic names (e.g. ``/arm``).
    """
    p = preset(params) if isinstance(params, str) else params
    drv = MuscleDriver(DriverConfig(hs_params=p, initial_hs_length_nm=initial_length_nm,
                                    cross_section_area_m2=area_m2 if area_m2 > 0 else 1.0,
                                    backend=resolve_backend(backend)))
    inf = float("inf")
    held = CommandSet([CommandSpec("activation", "activation", "", 0.0, 1.0),
                       CommandSpec("length_cmd", "length_cmd_nm", "nm", -inf, inf,
                                   initial=initial_length_nm)])
    loop = MuscleLoop.single(drv, held, dt_s, area_m2=area_m2, max_catchup_steps=10_000_000)
    cmd_t = {k: f"{prefix}/{k}" for k in loop.command_keys}
    out_t = {k: f"{prefix}/{k}" for k in loop.output_keys}
    applied = f"{prefix}/muscle/applied"
    meta = run_metadata(
        package_version=__version__, params_json=p.to_json(), dt_s=dt_s,
        backend=loop.backend, initial_length_nm=initial_length_nm,
        initial_activation=0.0, cross_section_area_m2=area_m2, node_name=f"{prefix}/muscle",
        use_sim_time=True, applied_topic=applied, command_topics=cmd_t, output_topics=out_t,
        model_state=drv.get_state(), steps_since_reset=0, started_clock_ns=start_ns,
        driver_config=loop.config.to_dict())
    rec = McapRecorder(path, meta, command_topics=cmd_t, output_topics=out_t,
                       applied_topic=applied, area_m2=lambda: area_m2)
    loop.tick(lambda: start_ns)  # anchors the schedule
    last: list[Any] = [None, None]
    with rec.writer:
        for k, row in enumerate(commands):
            t = start_ns + (k + 1) * tick_ns
            reset = k in resets
            if reset:  # the held commands go back to their initial values
                loop.reset(t - tick_ns)
            for i, topic in enumerate(("activation", "length_cmd")):
                value = float(row[i])
                if value != last[i] or reset:
                    loop.commands.set(topic, value)
                if value != last[i]:  # received only when it changes
                    rec.on_command(t - tick_ns // 2, topic, value, True, "")
                    last[i] = value
            res = loop.tick(lambda t=t: t, record=True)
            if res.record is None:
                continue
            rec.on_tick_applied(res.record)
            rec.on_outputs(t, dict(zip(loop.output_keys, res.values[0])))
    return Path(path)
