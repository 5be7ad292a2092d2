"""The co-simulation step over ROS 2: muscle_node's service side and a simulator's client.

One stamped request, one stamped reply, both ``sensor_msgs/msg/JointState`` on the
muscle node's relative topics ``cosim/request`` and ``cosim/reply`` (reliable, KEEP_LAST
``COSIM_QOS_DEPTH``); the protocol is :mod:`xbridge_ros.runtime.cosim`, the contract
docs/cosim.md. Request: ``header.stamp`` = the end time t_{k+1} of the step (t0 for a
start), ``name`` = ``<muscle>/<command>`` (``<command>`` on a node without ``muscles``),
``position`` = the values in their topics' units; no names = start. Reply,
``header.stamp`` = the request's stamp:

* ``name`` = every muscle's name (a node without ``muscles``: its node name), then
  ``<muscle>/<quantity>`` for ``bound_fraction``, ``slack`` (1.0/0.0) and, with a
  spindle, ``ia_rate``, ``ii_rate`` (spikes/s);
* for the muscle entries ``position`` = length m (fibre, or MTU in mtu mode; as
  ``muscle_states``), ``velocity`` = its change over the step, m/s (0 in the start
  reply), ``effort`` = force (N with an area and in mtu mode, else N m^-2); for the
  quantity entries the value in ``position`` and NaN in ``velocity`` and ``effort``
  (JointState wants equal array lengths);
* a refused request gets a reply with no names and ``header.frame_id`` =
  ``"refused: <why>"``.

:class:`CosimService` is muscle_node's side (``step_mode:=cosim``): no tick timer; each
request runs in the executor's callback under the node's lock, through the node's own
tick (recording, per-muscle topics, ``muscle_states`` all as in a timed tick).
:class:`CosimClient` is a simulator's side: start, then one :meth:`CosimClient.step` per
simulator step; every request is re-sent until its reply comes (a lost request or reply
is then a duplicate, answered again), so neither start order nor a late side can lose a
step; no reply within the timeout: :class:`CosimTimeout`, one line naming the muscle
node.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..recording.cdr import JointStateEncoder
from ..runtime.cosim import (
    REFUSED_PREFIX,
    CosimDecodeError,
    CosimRefused,
    CosimSession,
    JointStateData,
    JointStateDecoder,
    decode_joint_state,
)

#: Topic names (relative to the muscle node's namespace).
REQUEST_TOPIC = "cosim/request"
REPLY_TOPIC = "cosim/reply"
#: History depth of both topics (reliable, KEEP_LAST).
COSIM_QOS_DEPTH = 100
#: The simulator re-sends an unanswered request every this many seconds.
RESEND_S = 0.2
#: The activity quantities of a reply: output key -> entry suffix.
_ACTIVITY = (("bound_fraction", "bound_fraction"), ("slack", "slack"),
             ("spindle/ia_rate", "ia_rate"), ("spindle/ii_rate", "ii_rate"))


class CosimError(RuntimeError):
    """The co-simulation cannot go on (a refused request); the message is one line."""


class CosimTimeout(CosimError):
    """No reply within the timeout; the message names the muscle node."""


def cosim_qos() -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=COSIM_QOS_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class ReplyLayout:
    """The reply's names and the CDR bytes of replies (laid out once).

    Args:
        loop: the muscle loop.
        labels: each muscle's name in the reply.
    """

    def __init__(self, loop: Any, labels: Sequence[str]) -> None:
        muscles = loop.muscles
        self._keys = tuple(m.output_keys for m in muscles)
        n = len(muscles)
        self._n = n
        self._scale = np.array([m.config.n_half_sarcomeres_in_series * 1e-9 for m in muscles])
        names = list(labels)
        self._slots: list[tuple[str, np.ndarray, np.ndarray]] = []
        for key, entry in _ACTIVITY:
            dest, src = [], []
            for i, (label, keys) in enumerate(zip(labels, self._keys)):
                if key in keys:
                    dest.append(len(names))
                    src.append(i)
                    names.append(f"{label}/{entry}")
            if dest:
                self._slots.append((key, np.array(dest, dtype=np.intp),
                                    np.array(src, dtype=np.intp)))
        self.names = tuple(names)
        total = len(names)
        self._enc = JointStateEncoder(names, (total, total, total))
        pos, vel, eff = self._enc.arrays
        vel[n:] = np.nan
        eff[n:] = np.nan
        self._prev: tuple[int, np.ndarray] | None = None
        #: The bytes of the last reply (re-sent for a duplicate).
        self.last: bytes | None = None
        # per muscle: where its reply entries come from in its values tuple (plain floats:
        # cheaper than arrays over the muscles up to hundreds of them)
        self._rows = []
        for i, (m, keys) in enumerate(zip(muscles, self._keys)):
            ix = {k: j for j, k in enumerate(keys)}
            if m.config.mode == "mtu":
                length = (ix["fiber_length"], ix["tendon_length"], 1.0)
            else:
                length = (ix["hs_length"], None, float(self._scale[i]))
            slots = [(int(dest[list(src).index(i)]), ix[key])
                     for key, dest, src in self._slots if i in src]
            self._rows.append((length, ix["force"], slots))
        self._prev_len = [0.0] * n

    def encode(self, t_ns: int, values: Any, start: bool = False) -> bytes:
        """The reply stamped t_ns of a tick's values (None: NaN everywhere)."""
        pos, vel, eff = self._enc.arrays
        n = self._n
        if values is None:
            pos[:] = np.nan
            vel[:n] = 0.0
            eff[:n] = np.nan
            self._prev = None
        else:
            prev_t = self._prev[0] if self._prev is not None else None
            fresh = start or prev_t is None or t_ns <= prev_t
            dt_s = 1.0 if fresh else (t_ns - prev_t) * 1e-9
            prev_len = self._prev_len
            for i, (row, ((i_len, i_tendon, scale), i_force, slots)) in enumerate(
                    zip(values, self._rows)):
                length = row[i_len] + row[i_tendon] if i_tendon is not None \
                    else row[i_len] * scale
                pos[i] = length
                vel[i] = 0.0 if fresh else (length - prev_len[i]) / dt_s
                prev_len[i] = length
                eff[i] = row[i_force]
                for dest, src in slots:
                    pos[dest] = row[src]
            self._prev = (t_ns, None)
        self.last = self._enc.encode(t_ns)
        return self.last


def refused_bytes(t_ns: int, why: str) -> bytes:
    """The reply to a refused request (no names; frame_id ``refused: <why>``)."""
    return JointStateEncoder([], (0, 0, 0), frame_id=REFUSED_PREFIX + why).encode(t_ns)


class CosimService:
    """muscle_node's co-simulation side (``step_mode:=cosim``; module doc).

    Args:
        node: the MuscleNode (its ``run_tick``, ``hold_commands``, ``take_commands``,
            ``lock``).
        loop: its muscle loop.
        labels: each muscle's name in the replies.
        max_steps: the most model steps one request may run (``max_catchup_steps``).
    """

    def __init__(self, node: Any, loop: Any, labels: Sequence[str], max_steps: int) -> None:
        from sensor_msgs.msg import JointState

        from ..runtime.throttle import ThrottledReporter

        self._node = node
        self.session = CosimSession(loop, max_steps)
        self.layout = ReplyLayout(loop, labels)
        qos = cosim_qos()
        self._pub = node.create_publisher(JointState, REPLY_TOPIC, qos)
        self._sub = node.create_subscription(JointState, REQUEST_TOPIC, self._on_request,
                                             qos, raw=True)
        self._warn = ThrottledReporter(1.0, node.get_logger().warning)
        self._decoder = JointStateDecoder()
        #: Wall time of each handled request's work in the node (decode to publish), ns.
        self.work_ns: list[int] = []

    def _on_request(self, data: bytes) -> None:
        t0 = time.perf_counter_ns()
        node, session = self._node, self.session
        try:
            req = self._decoder.decode(data)
        except CosimDecodeError as exc:
            session.counts["refused"] += 1
            self._warn.report(f"cosim/request: {exc}; ignored")
            return
        with node.lock:
            try:
                d = session.decide(req.stamp_ns, req.name, req.position)
            except CosimRefused as exc:
                self._warn.report(f"refused cosim/request stamped {req.stamp_ns} ns: {exc}")
                self._pub.publish(refused_bytes(req.stamp_ns, str(exc)))
                return
            if d.kind == "duplicate":
                last = self.layout.last
                if last is None:  # cannot happen: a duplicate follows a reply
                    last = self.layout.encode(d.t_ns, session.rest_outputs(), start=True)
                self._pub.publish(last)
                return
            if d.kind == "start":
                session.start(d.t_ns)
                node.forget_outputs()
                self._pub.publish(self.layout.encode(d.t_ns, session.rest_outputs(),
                                                     start=True))
                return
            self.hold(d)
            res = node.run_tick(lambda: d.t_ns, take=False)
            if res.steps != d.n_steps or res.error:
                why = res.error or f"ran {res.steps} of {d.n_steps} model steps"
                self._pub.publish(refused_bytes(d.t_ns, why))
                return
            self._pub.publish(self.layout.encode(d.t_ns, res.values))
            self.work_ns.append(time.perf_counter_ns() - t0)

    def hold(self, d: Any) -> None:
        """Hold a step's commands (checked by the session): through the node while it
        records (the recorders log them), else straight into the command sets."""
        node = self._node
        if node.recording_commands:
            for i, topic, value in d.commands:
                node.hold_commands(i, topic, (value,))
            return
        muscles = self.session.loop.muscles
        names = self.session.spec_names
        for i, topic, value in d.commands:
            muscles[i].commands.hold(names[(i, topic)], value)

    def summary(self) -> str:
        """One line: requests by kind and the median work per step request, us."""
        c = self.session.counts
        w = sorted(self.work_ns)
        med = f"{w[len(w) // 2] / 1e3:.1f}" if w else "nan"
        return (f"cosim: starts={c['start']} steps={c['step']} duplicates={c['duplicate']} "
                f"refused={c['refused']} step_work_us_median={med}")


class CosimClient:
    """A simulator's side of the co-simulation step (module doc).

    Args:
        node: the simulator's rclpy node.
        prefix: the muscle node's namespace relative to ``node``'s, with a trailing
            ``/`` (e.g. ``"arm/"``); "" = the same namespace.
        resend_s: an unanswered request is re-sent this often, s.
        polled: the thread that calls :meth:`wait` takes the replies itself (a wait set
            of the reply subscription, which no executor then serves): one thread
            hand-off fewer per step. False: the replies come through the executor that
            spins ``node`` on another thread.
    """

    def __init__(self, node: Any, prefix: str = "", resend_s: float = RESEND_S,
                 polled: bool = True) -> None:
        from sensor_msgs.msg import JointState

        self._node = node
        qos = cosim_qos()
        self._pub = node.create_publisher(JointState, prefix + REQUEST_TOPIC, qos)
        self._sub = node.create_subscription(JointState, prefix + REPLY_TOPIC, self._on_reply,
                                             qos, raw=True)
        self._wait_set = None
        if polled:
            from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

            # taken from the executors (they list a node's _subscriptions; rclpy has no
            # public polled subscription; muscle_node polls its commands the same way)
            node._subscriptions.remove(self._sub)
            self._wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)
        self._cond = threading.Condition()
        self._waiting: int | None = None
        self._reply: JointStateData | None = None
        self._data = b""
        self._sent_at = 0.0
        self._encoders: dict[tuple[str, ...], JointStateEncoder] = {}
        self.resend_s = float(resend_s)
        #: Requests re-sent because no reply came within resend_s.
        self.resent = 0
        self.stopping = False
        self.request_topic = node.resolve_topic_name(prefix + REQUEST_TOPIC)

    def _on_reply(self, data: bytes) -> None:
        try:
            r = decode_joint_state(data)
        except CosimDecodeError:
            return
        with self._cond:
            if r.stamp_ns == self._waiting and self._reply is None:
                self._reply = r
                self._cond.notify_all()

    def _poll(self, end: float, resend: float) -> None:
        """Take replies in this thread until the awaited one, the timeout or a stop."""
        ws, sub = self._wait_set, self._sub
        handle, typ = sub.handle, sub.msg_type
        while self._reply is None:
            now = time.monotonic()
            if now >= end or self.stopping:
                return
            if now >= resend:
                self._pub.publish(self._data)
                self.resent += 1
                resend = now + self.resend_s
            ws.clear_entities()
            with handle:
                ws.add_subscription(handle)
            # at most 0.1 s per wait, so that a stop is seen
            ws.wait(max(0, int((min(end, resend, now + 0.1) - now) * 1e9)))
            while True:
                with handle:
                    m = handle.take_message(typ, True)
                if m is None:
                    break
                self._on_reply(m[0])

    def close(self) -> None:
        """Give a polled reply subscription back to the node (before destroy_node)."""
        if self._wait_set is not None and self._sub not in self._node._subscriptions:
            self._node._subscriptions.append(self._sub)
            self._wait_set = None

    def server_name(self) -> str:
        """The muscle node(s) subscribing the request topic, or a sentence saying none."""
        infos = self._node.get_subscriptions_info_by_topic(self.request_topic)
        names = sorted({(i.node_namespace.rstrip("/") + "/" + i.node_name) for i in infos})
        return ", ".join(names) if names else f"no node subscribes {self.request_topic}"

    def wait_for_server(self, timeout_s: float) -> bool:
        """Wait until a muscle node subscribes the requests and publishes the replies."""
        end = time.monotonic() + timeout_s
        while not (self._pub.get_subscription_count() > 0
                   and self._sub.get_publisher_count() > 0):
            if time.monotonic() > end or self.stopping:
                return False
            time.sleep(0.01)
        return True

    def start(self, t0_ns: int, timeout_s: float) -> JointStateData:
        """Start a session at t0 (every muscle to rest); the reply (the rest state)."""
        return self.request(t0_ns, (), (), timeout_s)

    def step(self, t_end_ns: int, commands: Mapping[str, float],
             timeout_s: float) -> JointStateData:
        """One step to ``t_end_ns`` with ``commands`` (entry name -> value); its reply."""
        return self.request(t_end_ns, tuple(commands), tuple(commands.values()), timeout_s)

    def request(self, t_ns: int, names: Sequence[str], values: Sequence[float],
                timeout_s: float) -> JointStateData:
        """Send one request and wait for its reply (:meth:`send`, :meth:`wait`)."""
        self.send(t_ns, names, values)
        return self.wait(timeout_s)

    def send(self, t_ns: int, names: Sequence[str], values: Sequence[float]) -> None:
        """Send a request (stamp ``t_ns``, entry names, values); :meth:`wait` for its reply
        (work done in between overlaps the muscle's steps)."""
        key = tuple(names)
        enc = self._encoders.get(key)
        if enc is None:
            enc = self._encoders[key] = JointStateEncoder(key, (len(key), 0, 0))
        self._data = enc.encode(int(t_ns), values if key else None)
        with self._cond:
            self._waiting, self._reply = int(t_ns), None
        self._sent_at = time.monotonic()
        self._pub.publish(self._data)

    def wait(self, timeout_s: float) -> JointStateData:
        """The reply to the request sent last, re-sending it every ``resend_s``.

        Raises :class:`CosimError` (refused), :class:`CosimTimeout` (no reply)."""
        cond, t_ns = self._cond, self._waiting
        end, resend = self._sent_at + timeout_s, self._sent_at + self.resend_s
        if self._wait_set is not None:
            self._poll(end, resend)
        with cond:
            while self._reply is None:
                now = time.monotonic()
                if now >= end or self.stopping:
                    break
                if now >= resend:
                    self._pub.publish(self._data)
                    self.resent += 1
                    resend = now + self.resend_s
                cond.wait(min(end, resend) - now)
            r, self._waiting = self._reply, None
        if r is None:
            if self.stopping:
                raise CosimError("stopped while waiting for a reply")
            raise CosimTimeout(f"no reply from the muscle node {self.server_name()} within "
                               f"{timeout_s:g} s to the request stamped {t_ns} ns (re-sent "
                               f"every {self.resend_s:g} s); is it running with "
                               f"step_mode:=cosim?")
        if r.frame_id.startswith(REFUSED_PREFIX):
            raise CosimError(f"the muscle node {self.server_name()} refused the request "
                             f"stamped {t_ns} ns: {r.frame_id[len(REFUSED_PREFIX):]}")
        return r


def reply_values(r: JointStateData) -> dict[str, tuple[float, float, float]]:
    """name -> (position, velocity, effort) of a reply."""
    return {n: (p, v, e) for n, p, v, e in zip(r.name, r.position, r.velocity, r.effort)}
