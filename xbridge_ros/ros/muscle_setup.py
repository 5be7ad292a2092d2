"""The set-up steps of muscle_node, in the order the node runs them.

:class:`~xbridge_ros.ros.muscle_node.MuscleNode` starts in three steps, each callable on
its own (tests do):

1. **parameters** -- :func:`read_parameters` declares the node's parameters (and the
   ``<muscle>.<parameter>`` ones of each muscle) on a node and returns them checked, as
   a :class:`NodeParameters`; :func:`check_parameters` is its ROS-free half (the values
   alone).
2. **loop** -- :func:`build_node_loop` builds the :class:`~xbridge_ros.runtime.loop.MuscleLoop`
   those values describe; no node is needed.
3. **entities** -- the node's publishers, subscriptions, services, timers, recording and
   co-simulation service (methods of the node, since they hold its callbacks), with the
   QoS profiles of :func:`node_qos` and the timed-command queue of :func:`timed_commands`.

Every bad value is a :class:`NodeStartupError` with one line saying why.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..runtime.loop import MuscleLoop
from ..runtime.muscle_config import MuscleConfigError, build_loop, check_muscle_names
from ..runtime.timed import TimedCommands
from .muscle_parameters import (
    EXECUTORS,
    MUSCLE_PARAMETERS,
    TICK_SOURCES,
    blame_muscle,
    muscle_parameter_specs,
)
from .parameters import declare_parameters

#: ``qos_reliability`` / ``qos_command_reliability`` value -> rclpy policy.
RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE,
               "best_effort": ReliabilityPolicy.BEST_EFFORT}
STEP_MODES = ("tick", "cosim")


class NodeStartupError(RuntimeError):
    """The node's parameters do not describe a runnable muscle; the message says why."""


@dataclass(frozen=True)
class NodeParameters:
    """The checked parameters of one muscle_node (step 1 of its set-up)."""

    #: node-level parameter name -> value
    values: dict[str, Any]
    #: muscle name -> its values (node-level ones with its ``<muscle>.*`` overrides)
    per_muscle: dict[str, dict[str, Any]]
    #: whether the node runs on /clock
    sim_time: bool
    #: the executor to spin with: ``single_threaded`` or ``events`` (``auto`` resolved)
    executor_kind: str
    #: what drives the ticks: ``thread`` (WallTicker) or ``timer`` (rclpy timer)
    tick_source: str


def check_parameters(v: dict[str, Any], sim_time: bool,
                     warn: Callable[[str], None] = lambda text: None) -> tuple[str, str]:
    """The node-level checks that need no loop; (executor kind, tick source) resolved.

    ``auto`` executor: events on the wall clock, where the tick thread then shares the
    interpreter with an executor that takes each command in C++ (with the
    SingleThreadedExecutor a 1 kHz command stream costs ~0.15 ms of Python per message
    and doubles the tick jitter); single_threaded under sim time. The tick source is the
    thread except with ``tick_source`` timer or under sim time. ``warn`` gets the
    warnings (a priority that cannot apply).

    Raises:
        NodeStartupError: a value is not one of its choices, or the tick thread is asked
            for under sim time.
    """
    if v["qos_reliability"] not in RELIABILITY:
        raise NodeStartupError(
            f"parameter qos_reliability={v['qos_reliability']!r} must be one of "
            f"{', '.join(RELIABILITY)}")
    if v["executor"] not in EXECUTORS:
        raise NodeStartupError(f"parameter executor={v['executor']!r} must be one of "
                               f"{', '.join(EXECUTORS)}")
    executor_kind = str(v["executor"])
    if executor_kind == "auto":
        executor_kind = "single_threaded" if sim_time else "events"
    if v["step_mode"] not in STEP_MODES:
        raise NodeStartupError(f"parameter step_mode={v['step_mode']!r} must be one of "
                               f"{', '.join(STEP_MODES)}")
    if v["tick_source"] not in TICK_SOURCES:
        raise NodeStartupError(f"parameter tick_source={v['tick_source']!r} must be one "
                               f"of {', '.join(TICK_SOURCES)}")
    if int(v["tick_thread_priority"]) and (v["tick_source"] == "timer" or sim_time):
        warn("tick_thread_priority applies to the tick thread only "
             "(tick_source thread, wall clock); ignored")
    if v["tick_source"] == "thread" and sim_time:
        raise NodeStartupError("parameter tick_source='thread' ticks on the wall clock "
                               "only; use timer (or auto) with use_sim_time")
    tick_source = "timer" if v["tick_source"] == "timer" or sim_time else "thread"
    return executor_kind, tick_source


def read_parameters(node: Any) -> NodeParameters:
    """Step 1: declare the muscle_node parameters on ``node`` and check them.

    Declares the node-level table (:data:`~xbridge_ros.ros.muscle_parameters.MUSCLE_PARAMETERS`),
    then for each name in ``muscles`` its ``<name>.<parameter>`` ones, defaulting to the
    node-level value. Builds nothing.

    Raises:
        NodeStartupError: a bad value or muscle name.
    """
    v = declare_parameters(node, MUSCLE_PARAMETERS.values(), NodeStartupError)
    try:
        names = check_muscle_names(list(v["muscles"]))
    except MuscleConfigError as exc:
        raise NodeStartupError(str(exc)) from None
    per_muscle: dict[str, dict[str, Any]] = {}
    for name in names:  # <name>.<parameter>, defaulting to the node-level value
        mv = dict(v)
        for key, value in declare_parameters(node, muscle_parameter_specs(name, v),
                                             NodeStartupError).items():
            mv[key[len(name) + 1:]] = value
        per_muscle[name] = mv
    sim = bool(node.get_parameter("use_sim_time").value)
    executor_kind, tick_source = check_parameters(v, sim, node.get_logger().warning)
    return NodeParameters(v, per_muscle, sim, executor_kind, tick_source)


def build_node_loop(p: NodeParameters) -> MuscleLoop:
    """Step 2: the muscle loop the parameters describe (anchored at
    ``sim_time_anchor_s`` under sim time, for a lockstep simulator).

    Raises:
        NodeStartupError: the values do not make a model (the message names the muscle).
    """
    v = p.values
    try:
        loop = build_loop(v, sim_time=p.sim_time, muscles=p.per_muscle)
    except MuscleConfigError as exc:
        raise NodeStartupError(blame_muscle(str(exc), v, p.per_muscle,
                                            sim_time=p.sim_time)) from None
    if p.sim_time and float(v["sim_time_anchor_s"]) > 0.0:
        # a lockstep simulator's anchor: the first /clock after it runs its steps
        loop.scheduler.anchor_at(round(float(v["sim_time_anchor_s"]) * 1e9))
    return loop


def node_qos(v: dict[str, Any]) -> tuple[QoSProfile, QoSProfile]:
    """The QoS profiles of the node's outputs and of its commands.

    Commands are best effort by default, which every publisher reaches (a reliable
    subscription misses best-effort publishers).

    Raises:
        NodeStartupError: ``qos_command_reliability`` is not one of its choices.
    """
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(v["qos_depth"]),
                     reliability=RELIABILITY[v["qos_reliability"]],
                     durability=DurabilityPolicy.VOLATILE)
    if v["qos_command_reliability"] not in RELIABILITY:
        raise NodeStartupError(
            f"parameter qos_command_reliability={v['qos_command_reliability']!r} must "
            f"be one of {', '.join(RELIABILITY)}")
    cmd_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST,
                         depth=int(v["qos_command_depth"]),
                         reliability=RELIABILITY[v["qos_command_reliability"]],
                         durability=DurabilityPolicy.VOLATILE)
    return qos, cmd_qos


def timed_commands(v: dict[str, Any]) -> TimedCommands:
    """The queue of stamped commands (``timed_command_interpolation``).

    Raises:
        NodeStartupError: an unknown interpolation.
    """
    try:
        return TimedCommands(v["timed_command_interpolation"])
    except ValueError as exc:
        raise NodeStartupError(f"parameter timed_command_interpolation: {exc}") from None
