"""muscle_node's interfaces for a set of muscles, in standard stamped messages.

:class:`MuscleStateOutputs` publishes, once per tick that ran steps, two
``sensor_msgs/JointState`` messages stamped with the model time of the published step on
the node's clock (``/clock`` under ``use_sim_time``):

* ``muscle_states`` (the primary output): ``name`` = the muscle names (a node without
  ``muscles``: its node name), ``position`` = length in m (the fibre length,
  ``n_half_sarcomeres_in_series`` x half-sarcomere length, in length and force mode; the
  muscle-tendon length, fibre + tendon, in mtu mode), ``velocity`` = lengthening velocity
  in m/s (the change of that length over the model time since the previous published
  state; 0 for the first state after start or reset), ``effort`` = force as the per-muscle
  ``force`` topic gives it (N when ``cross_section_area_m2`` > 0 and always in mtu mode,
  else stress in N m^-2).
* ``muscle_activity``: one entry per muscle and quantity, ``name`` = ``<muscle>/<quantity>``
  and the value in ``position``: ``bound_fraction`` (fraction of myosin heads bound),
  ``slack`` (1.0 slack, 0.0 not), and with a spindle ``ia_rate`` and ``ii_rate``
  (spikes/s). ``velocity`` and ``effort`` are empty. (A JointState, so that ros2 tools,
  PlotJuggler and Foxglove plot every entry by name without plugins.)

:class:`ArrayCommands` takes ``std_msgs/Float64MultiArray`` commands for all muscles in
``muscles`` order, as ros2_controllers' forward command controllers do: ``activations``
(when every muscle takes an activation), ``length_cmds`` (nm; every muscle in length
mode), ``mtu_length_cmds`` (m; every muscle in mtu mode), ``force_cmds`` (every muscle in
force mode). An array of the wrong length or with any value a muscle refuses is rejected
whole (nothing applied) with a throttled warning that names the muscle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..runtime.commands import CommandRejected
from ..runtime.loop import MuscleLoop
from ..runtime.throttle import ThrottledReporter

#: Array command topic -> the per-muscle command key it sets.
ARRAY_COMMANDS = {"activations": "activation", "length_cmds": "length_cmd",
                  "mtu_length_cmds": "mtu_length_cmd", "force_cmds": "force_cmd"}
#: Minimum time between two warnings about one array topic, s.
WARN_INTERVAL_S = 1.0


def stamp(t_ns: int) -> Time:
    """A builtin_interfaces/Time of a clock time in ns."""
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


class MuscleStateOutputs:
    """The stamped ``muscle_states`` and ``muscle_activity`` outputs (module docstring).

    Args:
        node: the MuscleNode.
        loop: its muscle loop.
        labels: the name of each muscle in the messages.
        qos: their QoS profile.
        overrides: rclpy QoSOverridingOptions for both publishers (or None).
    """

    def __init__(self, node: Any, loop: MuscleLoop, labels: Sequence[str], qos: Any,
                 overrides: Any = None) -> None:
        self._loop = loop
        self._pub = node.create_publisher(JointState, "muscle_states", qos,
                                          qos_overriding_options=overrides)
        self._pub_activity = node.create_publisher(JointState, "muscle_activity", qos,
                                                   qos_overriding_options=overrides)
        self._msg = JointState(name=list(labels))
        self._activity = JointState()
        # per muscle: how to get its SI length, and where its activity values are
        self._length_of = []
        names, self._activity_index = [], []
        for label, m in zip(labels, loop.muscles):
            keys = m.output_keys
            if m.config.mode == "mtu":
                fi, ti = keys.index("fiber_length"), keys.index("tendon_length")
                self._length_of.append(lambda v, fi=fi, ti=ti: v[fi] + v[ti])
            else:
                scale = m.config.n_half_sarcomeres_in_series * 1e-9
                hi = keys.index("hs_length")
                self._length_of.append(lambda v, hi=hi, scale=scale: v[hi] * scale)
            idx = [keys.index("bound_fraction"), keys.index("slack")]
            names += [f"{label}/bound_fraction", f"{label}/slack"]
            if "spindle/ia_rate" in keys:
                idx += [keys.index("spindle/ia_rate"), keys.index("spindle/ii_rate")]
                names += [f"{label}/ia_rate", f"{label}/ii_rate"]
            self._activity_index.append(idx)
        self._activity.name = names
        self._force_index = [m.output_keys.index("force") for m in loop.muscles]
        n = len(loop.muscles)
        self._last_length: list[float] = [math.nan] * n
        self._last_t_ns: list[int | None] = [None] * n

    def forget(self, index: int | None = None) -> None:
        """After a reset: the next velocity of that muscle (None: of every muscle) is 0."""
        for i in range(len(self._last_t_ns)) if index is None else (index,):
            self._last_t_ns[i] = None

    def publish(self, values: Sequence[Sequence[Any]]) -> None:
        """Publish the outputs of a tick (per muscle, in its output keys' order)."""
        states = self._pub.get_subscription_count()
        activity = self._pub_activity.get_subscription_count()
        t_ns = self._loop.scheduler.model_time_ns
        if t_ns is None:
            return
        pos = [f(v) for f, v in zip(self._length_of, values)]
        if states:
            vel = []
            for i, L in enumerate(pos):
                t0 = self._last_t_ns[i]
                vel.append(0.0 if t0 is None or t_ns == t0
                           else (L - self._last_length[i]) / ((t_ns - t0) * 1e-9))
            msg = self._msg
            msg.header.stamp = stamp(t_ns)
            msg.position = pos
            msg.velocity = vel
            msg.effort = [float(v[i]) for v, i in zip(values, self._force_index)]
            self._pub.publish(msg)
        for i, L in enumerate(pos):
            self._last_length[i], self._last_t_ns[i] = L, t_ns
        if activity:
            msg = self._activity
            msg.header.stamp = stamp(t_ns)
            msg.position = [float(v[j]) for v, idx in zip(values, self._activity_index)
                            for j in idx]
            self._pub_activity.publish(msg)


class ArrayCommands:
    """``Float64MultiArray`` commands for every muscle at once (module docstring).

    Args:
        node: the MuscleNode (its ``hold_command`` stores and records one command).
        loop: its muscle loop.
        qos: the command QoS.
        overrides: rclpy QoSOverridingOptions for the subscriptions (or None).
    """

    def __init__(self, node: Any, loop: MuscleLoop, qos: Any, overrides: Any = None) -> None:
        self._node = node
        self._loop = loop
        self.rejected_total = 0
        self.topics: list[str] = []
        log = node.get_logger()
        self._warn: dict[str, ThrottledReporter] = {}
        for topic, key in ARRAY_COMMANDS.items():
            if all(key in m.command_keys for m in loop.muscles):
                self.topics.append(topic)
                self._warn[topic] = ThrottledReporter(WARN_INTERVAL_S, log.warning)
                node.subscribe_command(Float64MultiArray, topic, self._callback(topic, key),
                                       qos, overrides)

    def _callback(self, topic: str, key: str):
        def cb(msg: Float64MultiArray) -> None:
            self.apply(topic, key, msg.data)
        return cb

    def apply(self, topic: str, key: str, data: Sequence[float]) -> bool:
        """Check every value, then hold all of them; False (nothing held) if any is bad."""
        muscles = self._loop.muscles
        reason = ""
        if len(data) != len(muscles):
            reason = (f"has {len(data)} values for {len(muscles)} muscles "
                      f"({', '.join(m.name or 'muscle' for m in muscles)})")
        else:
            for m, value in zip(muscles, data):
                try:
                    m.commands.check(key, value)
                except CommandRejected as exc:
                    reason = f"muscle {m.name or 'muscle'}: {exc}"
                    break
        if reason:
            self.rejected_total += 1
            self._warn[topic].report(f"rejected {topic} array: {reason}; nothing applied "
                                     f"({self.rejected_total} arrays rejected so far)")
            return False
        for i, value in enumerate(data):
            self._node.hold_command(i, key, float(value))
        return True
