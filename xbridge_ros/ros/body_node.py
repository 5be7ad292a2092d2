"""``body_node``: the MuJoCo hopper as a ROS 2 node, the clock of the closed loop.

It runs :class:`xbridge_ros.body.loop.BodyLoop` (the same coupling rule as the offline
loop) with the muscle in a ``muscle_node`` process, coupled in one of two ways
(parameter ``coupling``; :func:`xbridge_ros.body.muscles.muscle_node_parameters_for`
gives the muscle's parameters for each):

* ``cosim``: the co-simulation step (docs/cosim.md; muscle_node ``step_mode:=cosim``, no
  sim time): a start request at the anchor, then per loop step k one ``cosim/request``
  (a_k, L_k, stamped t_{k+1}) and one ``cosim/reply`` (F_k, Ia(t_{k+1}), the echoed
  length and slack), through :class:`xbridge_ros.ros.cosim.CosimClient` (re-sent until
  answered; no reply within ``muscle_timeout_s``: one error line naming the muscle
  node, exit 1); the previous step's outputs are published while the muscle steps;
* ``clock`` (the default): the ``/clock`` lockstep below, muscle_node (``mode:=mtu``,
``tendon_model:=none``, ``spindle_enabled:=true``, ``use_sim_time:=true``,
``publish_rate_hz = 1 / loop_dt_s``, ``sim_time_anchor_s`` = ``anchor_time_s``: the
muscle's schedule is anchored there from the start, so no lost or coalesced anchor
``/clock`` can shift it; see docs/hopping.md). Handshake of loop step k:

1. publish ``activation`` (a_k) and ``mtu_length_cmd`` (L_k, m) (and ``mtu_velocity``,
   m/s, for plotting; reliable QoS);
2. publish ``/clock`` = anchor + (k + 1) dt: the muscle ticks once and runs its model
   steps of [t_k, t_{k+1}] with (a_k, L_k). The commands were written before the clock by
   the same DDS participant, and arrive before it; the muscle's executor takes every
   message that arrived in one wait before its tick timer, which becomes ready only after
   the /clock callback (see docs/hopping.md for the argument and its limit). While
   waiting, the same /clock is re-sent every RESEND_S (the muscle's /clock subscription is
   best effort; the same time again runs no step);
3. wait for the muscle's stamped outputs of that tick, ``muscle_states`` and
   ``muscle_activity`` (sensor_msgs/JointState, ``header.stamp`` = the model time of the
   step, so = t_{k+1} on the shared /clock): F_k = the state's effort, Ia(t_{k+1}) and
   slack from the activity. No answer within ``muscle_timeout_s`` -> one clear error
   line, the recording is closed, exit 1 (never a deadlock). The echoed MTU length must
   equal L_k unless the fibre is slack: else the muscle ran on a stale length -> error;
4. apply F_k over the step (MuJoCo); the body state stamped t_{k+1} (and the recording's
   row of step k) is published after the /clock of step k + 1, while the muscle runs it.

A non-finite force or Ia -> error, exit 1. Topics (relative names; SI units):
``body/joint_states`` (sensor_msgs/JointState: ``hop_z`` torso height m / velocity m/s /
effort = ground force N; ``leg`` extension m / velocity m/s / effort = muscle force N),
``body/ground_wrench`` (geometry_msgs/WrenchStamped, force.z = ground normal force N,
> 0 in contact), ``body/contact`` (std_msgs/Bool), ``reflex/feed_forward``,
``reflex/delayed_ia`` (std_msgs/Float64). ``record_path`` writes the whole run (body,
muscle and reflex signals, one row per step) to one MCAP; :mod:`xbridge_ros.body.replay`
re-runs it offline and checks it.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from typing import Any

from ..body.loop import RECORD_FIELDS, BodyLoop, LoopConfig, LoopError, Perturbation
from ..body.muscles import (  # noqa: F401 (muscle_node_parameters_for: re-exported)
    ANCHOR_TIME_S,
    COUPLINGS,
    load_hopper_muscle,
    muscle_node_parameters_for,
)
from ..body.reflex import ReflexParams
from ..core.params import ParameterError

#: Parameters: name -> (default, description). Reflex and perturbation fields are added.
PARAMS: dict[str, tuple[Any, str]] = {
    "model_path": ("", "MJCF of the body ('' = the shipped config/models/hopper.xml)"),
    "muscle_file": ("", "hopper muscle file ('' = the shipped hopper_muscle.yaml); its "
                        "dt_s sets the muscle steps per loop step"),
    "loop_dt_s": (0.001, "loop step, s (the muscle ticks once per step)"),
    "duration_s": (2.0, "run length, s of simulated time; then the node exits 0"),
    "initial_height_m": (0.30, "torso height at the start (a drop), m"),
    "anchor_time_s": (ANCHOR_TIME_S, "/clock value of the muscle's anchor (no step), s: "
                                     "the muscle's sim_time_anchor_s"),
    "muscle_timeout_s": (5.0, "longest wait for the muscle's answer to one step, s"),
    "startup_timeout_s": (60.0, "longest wait for the muscle to appear on the graph, s"),
    "first_step_timeout_s": (60.0, "longest wait for the muscle's answer to step 0 (may "
                                   "include its lazy start-up work), s"),
    "record_path": ("", "MCAP file (*.mcap) or rosbag2 directory of the whole run; '' = none"),
    "perturbation_drop_m": (0.0, "floor step down, m (0 = none)"),
    "perturbation_after_s": (0.0, "the floor drops at the first flight step after this, s"),
    "coupling": ("clock", "how the muscle is stepped: clock (the /clock lockstep: commands, "
                          "/clock, the muscle's stamped outputs; muscle_node under "
                          "use_sim_time) or cosim (one cosim/request and one cosim/reply per "
                          "step; muscle_node with step_mode:=cosim; docs/cosim.md)"),
}
for _f, _v in ReflexParams().to_dict().items():
    PARAMS[f"reflex_{_f}"] = (float(_v), f"reflex {_f} (xbridge_ros.body.reflex)")

#: While waiting for the muscle, /clock is published again every RESEND_S, s.
RESEND_S = 0.2
#: Row topic of a recording: all RECORD_FIELDS of a loop step as one Float64MultiArray.
ROW_TOPIC = "/hopping/loop_row"
#: Single-signal topics of a recording: name -> RECORD_FIELDS column.
SIGNAL_TOPICS = {"/hopping/activation": "activation", "/hopping/mtu_length": "mtu_length_m",
                 "/hopping/force": "force_N", "/hopping/ia_rate": "ia_rate_spikes_per_s",
                 "/hopping/height": "height_m", "/hopping/contact": "contact"}


class BodyStartupError(RuntimeError):
    """Bad parameters or body model: one line, exit 2."""


class _Stopped(Exception):
    """A stop signal ended the loop early (not an error)."""


def _make_node_class():
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool, Float64

    class BodyNode(Node):
        """The hopper node; the loop runs on a thread of its own (see the module doc)."""

        def __init__(self, **kwargs: Any) -> None:
            super().__init__("body_node", **kwargs)
            from rcl_interfaces.msg import ParameterDescriptor
            for name, (default, desc) in PARAMS.items():
                self.declare_parameter(name, default, ParameterDescriptor(description=desc))
            v = {n: self.get_parameter(n).value for n in PARAMS}
            if self.get_parameter("use_sim_time").value:
                raise BodyStartupError("body_node is the clock of the loop: run it without "
                                       "use_sim_time")
            try:
                reflex = ReflexParams.from_dict(
                    {f: v[f"reflex_{f}"] for f in ReflexParams().to_dict()})
                self.config = LoopConfig(
                    loop_dt_s=float(v["loop_dt_s"]), duration_s=float(v["duration_s"]),
                    initial_height_m=float(v["initial_height_m"]), reflex=reflex,
                    perturbation=Perturbation(float(v["perturbation_drop_m"]),
                                              float(v["perturbation_after_s"])))
                self.muscle = load_hopper_muscle(v["muscle_file"] or None)
                self.loop = BodyLoop(self.config, self.muscle.dt_s, v["model_path"] or None)
            except (ParameterError, ValueError) as exc:
                raise BodyStartupError(str(exc)) from None
            if abs(self.loop.hopper.mtu_rest_length_m - self.muscle.rest_mtu_length_m) \
                    > 1e-9 * self.muscle.rest_mtu_length_m:
                raise BodyStartupError(
                    f"the body's mtu_rest_length_m={self.loop.hopper.mtu_rest_length_m!r} m "
                    f"differs from the muscle's rest MTU length "
                    f"{self.muscle.rest_mtu_length_m!r} m")
            for n in ("muscle_timeout_s", "startup_timeout_s", "first_step_timeout_s",
                      "anchor_time_s"):
                if not (math.isfinite(float(v[n])) and float(v[n]) > 0):
                    raise BodyStartupError(f"{n}={v[n]!r} must be > 0 s")
            self.muscle_timeout_s = float(v["muscle_timeout_s"])
            self.startup_timeout_s = float(v["startup_timeout_s"])
            self.first_step_timeout_s = float(v["first_step_timeout_s"])
            self.coupling = str(v["coupling"])
            if self.coupling not in COUPLINGS:
                raise BodyStartupError(f"coupling={self.coupling!r} must be one of "
                                       f"{', '.join(COUPLINGS)}")
            self.dt_ns = int(round(self.config.loop_dt_s * 1e9))
            self.anchor_ns = int(round(float(v["anchor_time_s"]) * 1e9 / self.dt_ns)) \
                * self.dt_ns
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
            self._pub_act = self.create_publisher(Float64, "activation", qos)
            self._pub_len = self.create_publisher(Float64, "mtu_length_cmd", qos)
            self._pub_vel = self.create_publisher(Float64, "mtu_velocity", qos)
            self._pub_clock = self.create_publisher(Clock, "/clock", 10)
            self._pub_js = self.create_publisher(JointState, "body/joint_states", 10)
            self._pub_w = self.create_publisher(WrenchStamped, "body/ground_wrench", 10)
            self._pub_c = self.create_publisher(Bool, "body/contact", 10)
            self._pub_ff = self.create_publisher(Float64, "reflex/feed_forward", 10)
            self._pub_dia = self.create_publisher(Float64, "reflex/delayed_ia", 10)
            self._cond = threading.Condition()
            # the muscle's stamped outputs, keyed by stamp (ns): muscle_states gives
            # (MTU length m, force N), muscle_activity {quantity: value}
            self._states: dict[int, tuple[float, float]] = {}
            self._activity: dict[int, dict[str, float]] = {}
            self._last_stamp = {"muscle_states": None, "muscle_activity": None}
            self._subs = []
            self.cosim = None
            if self.coupling == "clock":
                self._subs = [
                    self.create_subscription(JointState, "muscle_states", self._on_states,
                                             qos),
                    self.create_subscription(JointState, "muscle_activity",
                                             self._on_activity, qos)]
            else:  # the muscle's commands and outputs go through the cosim step only
                from .cosim import CosimClient

                self.cosim = CosimClient(self)
            self._Clock, self._Float64, self._Bool = Clock, Float64, Bool
            self._JointState, self._Wrench = JointState, WrenchStamped
            self.writer = None
            if v["record_path"]:
                self.writer = self._open_recording(v["record_path"])
            self.error: str | None = None
            self.stopped_early = False
            self.done = False
            self.stopping = False
            self.wall_s = 0.0
            self.step_wait_s = 0.0
            self.physics_s = 0.0
            self.publish_s = 0.0  # publishing the previous step's outputs, within the wait
            self._thread = threading.Thread(target=self._run, name="body_loop", daemon=True)
            self._thread.start()

        def destroy_node(self) -> None:
            if self.cosim is not None:
                self.cosim.close()
            super().destroy_node()

        # ---------------------------------------------------------------- inputs
        @staticmethod
        def _stamp_ns(msg) -> int:
            return int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)

        def _on_states(self, msg) -> None:
            t = self._stamp_ns(msg)
            with self._cond:
                self._last_stamp["muscle_states"] = t
                if len(msg.position) and len(msg.effort):
                    self._states[t] = (float(msg.position[0]), float(msg.effort[0]))
                self._cond.notify_all()

        def _on_activity(self, msg) -> None:
            t = self._stamp_ns(msg)
            with self._cond:
                self._last_stamp["muscle_activity"] = t
                self._activity[t] = {name.rsplit("/", 1)[-1]: float(v)
                                     for name, v in zip(msg.name, msg.position)}
                self._cond.notify_all()

        def _open_recording(self, path: str):
            import json

            from ..recording import RecordingWriter

            topics = {ROW_TOPIC: "std_msgs/msg/Float64MultiArray"}
            topics.update({t: ("std_msgs/msg/Bool" if c == "contact" else
                               "std_msgs/msg/Float64") for t, c in SIGNAL_TOPICS.items()})
            meta = {"hopping": {
                "loop_config": json.dumps(self.config.to_dict()),
                "muscle_file": self.muscle.source,
                "muscle": json.dumps({"dt_s": self.muscle.dt_s,
                                      "n_half_sarcomeres_in_series":
                                          self.muscle.n_half_sarcomeres_in_series,
                                      "cross_section_area_m2": self.muscle.cross_section_area_m2,
                                      "spindle_settle_s": self.muscle.spindle_settle_s}),
                "hs_params": self.muscle.hs_params.to_json(),
                "model_path": str(self.loop.hopper.path),
                "row_fields": ",".join(RECORD_FIELDS), "source": "body_node"}}
            try:
                return RecordingWriter(path, topics, metadata=meta)
            except Exception as exc:
                raise BodyStartupError(f"cannot open record_path {path!r}: {exc}") from None

        def _wait_stamp(self, t_ns: int, timeout_s: float) -> bool:
            """Wait for the muscle's outputs stamped t_ns; re-send /clock t_ns every RESEND_S
            (the muscle's /clock subscription is best effort; the same time again runs no
            step)."""
            end = time.monotonic() + timeout_s
            resend = time.monotonic() + RESEND_S
            with self._cond:
                while t_ns not in self._states or t_ns not in self._activity:
                    now = time.monotonic()
                    if now >= end or self.stopping:
                        return False
                    if now >= resend:
                        self._publish_clock(t_ns)
                        resend = now + RESEND_S
                    self._cond.wait(min(end, resend) - now)
            return True

        def _publish_clock(self, t_ns: int) -> None:
            from builtin_interfaces.msg import Time
            self._pub_clock.publish(self._Clock(clock=Time(sec=t_ns // 10**9,
                                                           nanosec=t_ns % 10**9)))

        def _f64(self, pub, x: float) -> None:
            m = self._Float64()
            m.data = float(x)
            pub.publish(m)

        # ------------------------------------------------------------------ loop
        def _run(self) -> None:
            try:
                if self.coupling == "cosim":
                    self._loop_cosim()
                else:
                    self._loop()
            except _Stopped:
                self.stopped_early = True
            except LoopError as exc:
                self.error = str(exc)
            except Exception as exc:  # a bug: report it, end the process
                self.error = f"{type(exc).__name__}: {exc}"
            finally:
                if self.writer is not None:
                    self.writer.close()
                self.done = True

        def _wait_graph(self) -> None:
            end = time.monotonic() + self.startup_timeout_s
            pubs = (self._pub_act, self._pub_len, self._pub_clock)
            while True:
                ok = all(p.get_subscription_count() > 0 for p in pubs) and all(
                    s.get_publisher_count() > 0 for s in self._subs)
                if ok:
                    return
                if self.stopping:
                    raise _Stopped
                if time.monotonic() > end:
                    raise LoopError(
                        f"no muscle_node on the graph after startup_timeout_s="
                        f"{self.startup_timeout_s:g} s (needs subscribers of activation, "
                        f"mtu_length_cmd and /clock, publishers of muscle_states and "
                        f"muscle_activity in this namespace)")
                time.sleep(0.02)

        def _loop(self) -> None:
            self._wait_graph()
            for _ in range(3):  # the anchor tick (runs no model step; repeats are no-ops)
                self._publish_clock(self.anchor_ns)
                time.sleep(0.05)
            loop, n = self.loop, self.config.n_steps
            wall0 = time.perf_counter()
            # the outputs of step k - 1 (body state, recording row) are published while
            # the muscle runs step k: the same messages, off the loop's critical path
            pending: tuple | None = None
            for k in range(n):
                if self.stopping:
                    if pending is not None:
                        self._publish_outputs(*pending)
                    raise _Stopped
                a, L, v = loop.commands()
                self._f64(self._pub_act, a)
                self._f64(self._pub_len, L)
                self._f64(self._pub_vel, v)
                t_ns = self.anchor_ns + (k + 1) * self.dt_ns
                t_wait = time.perf_counter()
                self._publish_clock(t_ns)
                if pending is not None:
                    t_pub = time.perf_counter()
                    self._publish_outputs(*pending)
                    pending = None
                    self.publish_s += time.perf_counter() - t_pub
                # the first answer may include the muscle's lazy start-up work (kernel
                # loading): it gets the start-up timeout
                timeout = self.muscle_timeout_s if k > 0 else self.first_step_timeout_s
                if not self._wait_stamp(t_ns, timeout):
                    if self.stopping:
                        raise _Stopped
                    with self._cond:
                        last = dict(self._last_stamp)
                    raise LoopError(
                        f"the muscle did not answer step {k} (t = {loop.time_s:.6f} s) within "
                        f"{timeout:g} s: no muscle_states and muscle_activity stamped "
                        f"{t_ns} ns (last stamps: "
                        + ", ".join(f"{t} {v}" for t, v in last.items())
                        + "); is muscle_node running with use_sim_time:=true, "
                        f"sim_time_anchor_s:={self.anchor_ns * 1e-9:g}, mode:=mtu, "
                        f"spindle_enabled:=true and publish_rate_hz:="
                        f"{1.0 / self.config.loop_dt_s:g}?")
                self.step_wait_s += time.perf_counter() - t_wait
                with self._cond:
                    Lm, F = self._states.pop(t_ns)
                    act = self._activity.pop(t_ns)
                    for d in (self._states, self._activity):  # drop anything older
                        for old in [t for t in d if t < t_ns]:
                            del d[old]
                ia = act.get("ia_rate", float("nan"))
                slack = act.get("slack", 0.0) != 0.0
                if not slack and math.isfinite(Lm) and abs(Lm - L) > 1e-9 * L:
                    raise LoopError(f"step {k}: the muscle's MTU length {Lm!r} m is not the "
                                    f"commanded MTU length {L!r} m (a stale command: the "
                                    f"muscle ticked before it held mtu_length_cmd)")
                t_ph = time.perf_counter()
                loop.advance(F, ia)
                self.physics_s += time.perf_counter() - t_ph
                # the state at t_{k+1}, read now (the next commands() may move the floor)
                pending = (t_ns, loop.rows[-1], loop.hopper.state())
            if pending is not None:
                self._publish_outputs(*pending)
            self.wall_s = time.perf_counter() - wall0

        def _loop_cosim(self) -> None:
            """The loop on the co-simulation step (docs/cosim.md): per step one request
            (a_k, L_k, stamped t_{k+1}) and one reply (F_k, Ia(t_{k+1}))."""
            from .cosim import CosimError

            client = self.cosim
            if not client.wait_for_server(self.startup_timeout_s):
                if self.stopping:
                    raise _Stopped
                raise LoopError(
                    f"no muscle_node with step_mode:=cosim on the graph after "
                    f"startup_timeout_s={self.startup_timeout_s:g} s (needs a subscriber of "
                    f"{client.request_topic} and a publisher of its cosim/reply)")
            loop, n = self.loop, self.config.n_steps
            try:
                # the start: every muscle at rest, model time = the anchor (re-sent until
                # answered; it may include the muscle's lazy start-up work)
                rest = client.start(self.anchor_ns, self.first_step_timeout_s)
            except CosimError as exc:
                if self.stopping:
                    raise _Stopped from None
                raise LoopError(f"the co-simulation start failed: {exc}") from None
            names = list(rest.name)
            try:
                i_ia = next(i for i, nm in enumerate(names) if nm.endswith("/ia_rate"))
                i_slack = next(i for i, nm in enumerate(names) if nm.endswith("/slack"))
            except StopIteration:
                raise LoopError(f"the muscle's cosim reply has no ia_rate and slack entries "
                                f"({', '.join(names)}): is it in mode mtu with "
                                f"spindle_enabled:=true?") from None
            wall0 = time.perf_counter()
            pending: tuple | None = None
            cmd_names = ("activation", "mtu_length_cmd")
            for k in range(n):
                if self.stopping:
                    if pending is not None:
                        self._publish_outputs(*pending)
                    raise _Stopped
                a, L, _v = loop.commands()
                t_ns = self.anchor_ns + (k + 1) * self.dt_ns
                t_wait = time.perf_counter()
                client.send(t_ns, cmd_names, (a, L))
                if pending is not None:  # the last step's outputs, while the muscle steps
                    t_pub = time.perf_counter()
                    self._publish_outputs(*pending)
                    pending = None
                    self.publish_s += time.perf_counter() - t_pub
                try:  # step 0 may include the muscle's lazy start-up work (kernel loading)
                    r = client.wait(self.muscle_timeout_s if k > 0 else self.first_step_timeout_s)
                except CosimError as exc:
                    if self.stopping:
                        raise _Stopped from None
                    raise LoopError(f"step {k} (t = {loop.time_s:.6f} s): {exc}") from None
                self.step_wait_s += time.perf_counter() - t_wait
                Lm, F = r.position[0], r.effort[0]
                ia, slack = r.position[i_ia], r.position[i_slack] != 0.0
                if not slack and math.isfinite(Lm) and abs(Lm - L) > 1e-9 * L:
                    raise LoopError(f"step {k}: the muscle's MTU length {Lm!r} m is not the "
                                    f"commanded MTU length {L!r} m")
                t_ph = time.perf_counter()
                loop.advance(F, ia)
                self.physics_s += time.perf_counter() - t_ph
                pending = (t_ns, loop.rows[-1], loop.hopper.state())
            if pending is not None:
                self._publish_outputs(*pending)
            self.wall_s = time.perf_counter() - wall0

        def _publish_outputs(self, t_ns: int, row: tuple, st: Any) -> None:
            """Publish the body state of a step (stamped t_ns) and record its row."""
            self._publish_state(t_ns, row, st)
            rec = self.writer
            if rec is not None:
                items = {ROW_TOPIC: row}
                for topic, col in SIGNAL_TOPICS.items():
                    x = row[RECORD_FIELDS.index(col)]
                    items[topic] = bool(x) if col == "contact" else float(x)
                rec.write_many(t_ns, items)

        def _publish_state(self, t_ns: int, row: tuple, st: Any) -> None:
            from builtin_interfaces.msg import Time
            r = dict(zip(RECORD_FIELDS, row))
            stamp = Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)
            js = self._JointState()
            js.header.stamp = stamp
            js.header.frame_id = "world"
            js.name = ["hop_z", "leg"]
            js.position = [st.height_m, st.leg_extension_m]
            js.velocity = [st.velocity_m_per_s, st.leg_velocity_m_per_s]
            js.effort = [st.ground_force_N, r["force_N"]]
            self._pub_js.publish(js)
            w = self._Wrench()
            w.header.stamp = stamp
            w.header.frame_id = "world"
            w.wrench.force.z = st.ground_force_N
            self._pub_w.publish(w)
            b = self._Bool()
            b.data = bool(st.contact)
            self._pub_c.publish(b)
            self._f64(self._pub_ff, r["feed_forward"])
            self._f64(self._pub_dia, r["delayed_ia_spikes_per_s"])

        def summary(self) -> str:
            n = len(self.loop.rows)
            sim = n * self.config.loop_dt_s
            rtf = sim / self.wall_s if self.wall_s > 0 else float("nan")
            return (f"steps={n} sim_s={sim:.3f} wall_s={self.wall_s:.3f} "
                    f"real_time_factor={rtf:.3f} muscle_wait_s={self.step_wait_s:.3f} "
                    f"physics_s={self.physics_s:.3f} outputs_publish_s={self.publish_s:.3f} "
                    f"coupling={self.coupling}"
                    + (f" resent={self.cosim.resent}" if self.cosim is not None else ""))

    return BodyNode


def main(args: list[str] | None = None) -> int:
    """Entry point of ``body_node``: run the loop for ``duration_s``; 0 when done, 1 on a loop
    error (one line), 2 on bad parameters or body model (one line)."""
    from rclpy.experimental import EventsExecutor

    from .node_process import run_node

    holder: list[Any] = []

    def factory():
        cls = _make_node_class()
        node = cls()
        holder.append(node)
        return node

    def on_exit(node) -> None:
        node.stopping = True
        node._thread.join(timeout=5.0)
        if node.error is None and node.done and not node.stopped_early:
            print(f"[body_node] done: {node.summary()}", file=sys.stderr, flush=True)
        elif node.stopped_early:
            print(f"[body_node] stopped: {node.summary()}", file=sys.stderr, flush=True)

    code = run_node("body_node", factory, (BodyStartupError,), args=args,
                    ros_node=lambda n: n, make_executor=lambda n: EventsExecutor(),
                    destroy=lambda n: n.destroy_node(), poll_s=0.1,
                    keep_spinning=lambda n: not n.done, on_exit=on_exit)
    if holder and holder[0].error is not None:
        print(f"[body_node] error: {holder[0].error}", file=sys.stderr, flush=True)
        return 1
    return code


if __name__ == "__main__":
    sys.exit(main())
