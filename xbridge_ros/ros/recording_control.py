"""Recording of a muscle_node run: ``record_path`` from start-up and the ``~/record`` service.

:class:`RecordingControl` owns the node's MCAP recorder
(:class:`~xbridge_ros.recording.recorder.McapRecorder`): it opens it with the ``xbridge``
metadata of the node's muscle loop (so a recording started mid-run replays exactly),
attaches it to the node's recorder hooks, flushes it on a steady-clock timer (so a run
whose clock stands still is still on disk), and closes it on ``~/record`` false or
shutdown. Command channels carry the QoS their publishers offer, as the graph reports
them when the recording starts (what rosbag2 records); outputs the node's own.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from std_srvs.srv import SetBool

from .. import __version__
from ..recording import RecordingError
from ..recording.qos import qos_from_endpoints
from ..recording.recorder import STATE_TYPES, McapRecorder, free_path, run_metadata
from ..runtime.loop import MuscleLoop

#: The diagnostics topic the node publishes (and records).
DIAGNOSTICS_TOPIC = "/diagnostics"


class RecordingControl:
    """The node's MCAP recording and its ``~/record`` service (see the module docstring).

    Args:
        node: the MuscleNode (entities, logger, clock, recorder hooks, lock).
        loop: the node's muscle loop (configuration and state for the metadata).
        initial_activation: the activation held at start and after reset, fraction.
        qos: the offered QoS of the node's topics.
        outputs: output key -> resolved topic name, in publishing order.
        locked: wraps a callback so that it runs under the node's lock.
    """

    def __init__(self, node: Any, loop: MuscleLoop, *, initial_activation: float, qos: Any,
                 outputs: dict[str, str], locked: Callable[[Any], Any]) -> None:
        self._node = node
        self._loop = loop
        self._initial_activation = initial_activation
        self._qos = qos
        self._outputs = outputs
        self._locked = locked
        self.recorder: McapRecorder | None = None
        self._failed = ""
        #: Ticks and messages the recordings stopped so far dropped (writer behind).
        self.dropped_ticks_before = 0
        self.dropped_messages_before = 0
        self._flush_timer = None
        node.create_service(SetBool, "~/record", locked(self._on_record))

    def start(self, path: str) -> McapRecorder:
        """Start recording to ``path`` (see :meth:`target`); returns the recorder.

        Raises RecordingError if the file cannot be created.
        """
        node, loop = self._node, self._loop
        target = self.target(path)
        # commands that arrived before the start are held now, not recorded as received
        # (the recording's initial state holds them)
        node.take_commands()
        # channels by the resolved names of the muscles' topics (with per_muscle_topics
        # false, array commands are recorded per muscle under these names too)
        commands = {}
        for m in loop.muscles:
            for short in m.commands.topics:
                key = f"{m.name}/{short}" if m.name else short
                commands[key] = node.resolve_topic_name(key)
        applied = node.resolve_topic_name("~/applied")
        muscles, channels = [], []
        if len(loop.muscles) > 1:
            for m in loop.muscles:
                names = tuple(m.commands.snapshot())
                act = m.commands.values.get("activation", 0.0)
                muscles.append({"name": m.name, "driver_config": m.config.to_dict(),
                                "commands": list(names), "initial_activation": act})
                channels.append((m.name, names, lambda m=m: m.area_m2))
        # what the node publishes for all muscles, recorded as published
        states = {k: node.resolve_topic_name(k) for k in STATE_TYPES}
        cfg = loop.config
        meta = run_metadata(
            package_version=__version__, params_json=cfg.params().to_json(),
            dt_s=loop.dt_s, backend=loop.backend,
            initial_length_nm=cfg.initial_hs_length_nm,
            initial_activation=self._initial_activation,
            cross_section_area_m2=loop.area_m2, node_name=node.get_fully_qualified_name(),
            use_sim_time=node.use_sim_time, applied_topic=applied,
            command_topics=commands, output_topics=self._outputs,
            model_state=loop.get_state(), steps_since_reset=loop.steps_since_reset,
            started_clock_ns=node.get_clock().now().nanoseconds,
            driver_config=cfg.to_dict(), state_kind=loop.state_kind, muscles=muscles,
            state_topics=states)
        log = node.get_logger()
        rec = McapRecorder(target, meta, command_topics=commands, output_topics=self._outputs,
                           applied_topic=applied, area_m2=lambda: loop.area_m2,
                           qos=self._qos, resolve=node.resolve_topic_name,
                           on_error=log.error, muscles=channels, background=True,
                           state_topics=states, diagnostics_topic=DIAGNOSTICS_TOPIC,
                           on_drop=log.error,
                           command_qos={name: qos_from_endpoints(
                               node.get_publishers_info_by_topic(name))
                               for name in commands.values()})
        self.recorder = rec
        node.add_recorder(rec)
        # writes only happen on ticks and commands; flush also while the clock stands still
        def flush() -> None:
            node.flush_command_log()
            rec.maybe_flush()

        self._flush_timer = node.create_timer(
            0.25, self._locked(flush), clock=Clock(clock_type=ClockType.STEADY_TIME))
        log.info(f"recording to {rec.path}")
        return rec

    def status(self) -> dict[str, Any]:
        """state (``off``, ``recording`` or ``failed``), path, bytes on disk, messages
        written, the error that stopped the last recording ("" if none), ticks and
        messages dropped since start (the writer fell behind: queue full) and calls
        queued for the writer."""
        rec = self.recorder
        dropped = {"dropped_ticks": self.dropped_ticks_before,
                   "dropped_messages": self.dropped_messages_before, "queued": 0}
        if rec is None:
            return {"state": "off", "path": "", "bytes": 0, "messages": 0,
                    "failed": self._failed, **dropped}
        dropped = {"dropped_ticks": self.dropped_ticks_before + rec.dropped_ticks,
                   "dropped_messages": self.dropped_messages_before + rec.dropped_messages,
                   "queued": rec.queued}
        if rec.failed:
            self._failed = rec.failed
        try:
            size = rec.writer.mcap_path.stat().st_size
        except OSError:
            size = 0
        return {"state": "failed" if rec.failed else "recording", "path": str(rec.path),
                "bytes": size, "messages": rec.message_count, "failed": rec.failed or "",
                **dropped}

    def target(self, path: str) -> Path:
        """The file to record to: ``path`` (or a free numbered variant of it), else
        ``<cwd>/<node>_<UTC time>.mcap``."""
        if not path:
            stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
            return free_path(Path.cwd() / f"{self._node.get_name()}_{stamp}.mcap")
        target = Path(path).expanduser().absolute()
        free = free_path(target)
        if free != target:
            self._node.get_logger().warning(f"record_path {target} exists; recording to {free}")
        return free

    def stop(self) -> McapRecorder | None:
        """Stop and close the current recording (None if there was none)."""
        rec = self.recorder
        if rec is None:
            return None
        self._node.take_commands()  # what arrived before the stop is recorded
        self._node.flush_command_log()
        self.recorder = None
        if self._flush_timer is not None:
            self._node.destroy_timer(self._flush_timer)
            self._flush_timer = None
        self._node.remove_recorder(rec)
        rec.close()
        self.dropped_ticks_before += rec.dropped_ticks
        self.dropped_messages_before += rec.dropped_messages
        return rec

    def _on_record(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        """``~/record``: true starts recording (to ``record_path``, or a timestamped file in
        the working directory), false stops; the message says where."""
        rec = self.recorder
        if rec is not None and (rec.closed or rec.failed):  # stopped by a write error
            self.stop()
            rec = None
        if request.data:
            if rec is not None:
                response.success, response.message = True, f"already recording to {rec.path}"
                return response
            try:
                rec = self.start(self._node.get_parameter("record_path").value)
            except RecordingError as exc:
                response.success, response.message = False, f"cannot record: {exc}"
                self._node.get_logger().error(response.message)
                return response
            response.success, response.message = True, f"recording to {rec.path}"
        else:
            if rec is None:
                response.success, response.message = True, "not recording"
                return response
            self.stop()
            response.success = True
            response.message = f"stopped; wrote {rec.message_count} messages to {rec.path}"
            self._node.get_logger().info(response.message)
        return response
