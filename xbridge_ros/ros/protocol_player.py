"""protocol_player: play a protocol or the commands of a recording to a muscle over ROS 2.

Publishes ``activation`` (std_msgs/Float64, fraction 0..1) and ``length_cmd``
(std_msgs/Float64, half-sarcomere length command, nm), relative names, so a namespace
(``-r __ns:=/m1``) or a remap places the player next to the muscle it drives. The
source is either a named protocol of ``config/protocols`` (or a protocol YAML path;
parameter ``protocol``, one ``variant`` of a sweep) or the command channels of an MCAP
recording (parameter ``mcap_path``). See docs/protocol_player.md.

Two layers:

* ROS-free (importable without rclpy): :func:`schedule_from_protocol` and
  :func:`schedule_from_mcap` turn a source into a :class:`Schedule`, a time-ordered
  list of ``(t_s, topic, value)`` (:class:`ScheduledMessage`) with ``t_s`` in source
  seconds from the start. This is exactly the message sequence one cycle of the node
  publishes.
* The node (:class:`ProtocolPlayer`, :func:`main`): plays a schedule on the node clock
  (wall time, or ``/clock`` under ``use_sim_time``), message *i* of cycle *c* at
  ``anchor + (c * duration_s + t_s[i]) / rate_factor``.

Protocol timing: row k of a protocol's expansion is the input of model step k, which
runs from k dt to (k + 1) dt; the player publishes it at ``t_s = k dt`` so that a
muscle_node stepping at the same dt holds it for exactly that step. (The expansion's
``t`` column is ``(k + 1) dt - t0``, the time at which the step has *ended*, relative to
the protocol's t0.) One cycle lasts ``n_steps dt``.

Publication (protocols): by default ``on_change``: a topic is published at row k only
if its value differs from what it last published, or ``refresh_period_s`` has passed
since its last message, and always at row 0. muscle_node holds the last command until
the next message, so repeated values carry no information; long holds (the 10 s rests
of ``history``) then cost no traffic, ramps still send one message per step, and the
refresh lets a late subscriber or a lost best-effort message catch up within
``refresh_period_s``. ``publish_mode: every_step`` sends both topics at every row.
A recording is replayed message for message, with its log times.

Other length commands (parameters ``length_topic``, ``length_scale``,
``length_offset``): the length channel is published on ``length_topic`` (default
``length_cmd``) as ``length_scale * value + length_offset``. A protocol's lengths are
in nm, so ``length_scale`` is in (output unit) per nm: the MTU work loop
``workloop_mtu`` (MTU lengths in nm) plays onto muscle_node's ``mtu_length_cmd`` (m)
with ``length_topic:=mtu_length_cmd length_scale:=1e-9``. Schedules stay in source
units; the map is applied when publishing (:func:`scaled_value`).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from .parameters import ParameterSpec, declare_parameters, table, undeclared_overrides

__all__ = [
    "PUBLISH_MODES", "TOPICS", "PlayerError", "ProtocolPlayer", "Schedule",
    "ScheduledMessage", "held_values", "main", "scaled_value", "schedule_from_mcap",
    "schedule_from_protocol",
]

NODE_NAME = "protocol_player"
#: Stamped mode: how long the player listens for the muscle's rejections of its last
#: messages once they are acknowledged, s.
REJECTION_SETTLE_S = 0.3
#: The two topics the player publishes (relative names), in tie-break order.
TOPICS = ("activation", "length_cmd")
#: Values of the ``publish_mode`` parameter.
PUBLISH_MODES = ("on_change", "every_step")
_FLOAT64 = "std_msgs/msg/Float64"


class PlayerError(RuntimeError):
    """A source or parameter cannot be played; ``str(err)`` is a one-line explanation."""


class ScheduledMessage(NamedTuple):
    """One message of a schedule.

    Attributes:
        t_s: time from the start of the cycle, s (source time, before ``rate_factor``).
        topic: ``"activation"`` or ``"length_cmd"`` (relative topic name).
        value: the Float64 payload: activation fraction, or length command in nm.
    """

    t_s: float
    topic: str
    value: float


@dataclass(frozen=True)
class Schedule:
    """One cycle of messages to play, in time order (ties: activation first).

    Attributes:
        messages: the :class:`ScheduledMessage` list, ``t_s`` non-decreasing, first at 0.
        duration_s: length of one cycle, s (source time): a protocol's ``n_steps dt``;
            a recording's last log time (any channel) minus its first command's.
            A looping player starts the next cycle this long after the previous one.
        source: what was loaded, for logs (``"protocol demo variant 0 (demo)"``).
        initial_length_nm: the protocol's resting length before the first step, nm
            (``None`` for recordings); set muscle_node's ``initial_length_nm`` to it for
            an exact reproduction of the protocol.
        dt_s: the protocol's time step, s (``None`` for recordings).
        channels: for recordings, topic -> the recording channel it came from.
        notes: one-line notes about the source to log (e.g. a channel of a foreign bag
            whose schema cannot be parsed, skipped).
    """

    messages: tuple[ScheduledMessage, ...]
    duration_s: float
    source: str
    initial_length_nm: float | None = None
    dt_s: float | None = None
    channels: dict[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def __iter__(self):
        return iter(self.messages)

    def __len__(self) -> int:
        return len(self.messages)

    def count(self, topic: str) -> int:
        """Number of messages on ``topic`` in one cycle."""
        return sum(1 for m in self.messages if m.topic == topic)


def held_values(schedule: Schedule, times_s: Sequence[float]) -> dict[str, list[float | None]]:
    """What a command-holding consumer holds at given times (``None`` before any message).

    Args:
        schedule: the schedule.
        times_s: query times from the start of the cycle, s (a message at exactly a
            query time counts as received).

    Returns:
        ``{topic: [held value at each time]}`` for both :data:`TOPICS`.
    """
    import bisect

    out: dict[str, list[float | None]] = {}
    for topic in TOPICS:
        ts = [m.t_s for m in schedule.messages if m.topic == topic]
        vs = [m.value for m in schedule.messages if m.topic == topic]
        held: list[float | None] = []
        for t in times_s:
            i = bisect.bisect_right(ts, t + 1e-12)
            held.append(vs[i - 1] if i else None)
        out[topic] = held
    return out


def scaled_value(message: ScheduledMessage, length_scale: float = 1.0,
                 length_offset: float = 0.0) -> float:
    """The payload the player publishes for a message.

    Args:
        message: a schedule message.
        length_scale: factor on length-channel values, (output unit) per source unit
            (per nm for protocols; 1e-9 turns nm into m).
        length_offset: added to length-channel values after scaling, output unit.

    Returns:
        ``length_scale * value + length_offset`` for the length channel (``length_cmd``),
        the value unchanged for ``activation``.
    """
    if message.topic == "length_cmd":
        return length_scale * message.value + length_offset
    return message.value


# ------------------------------------------------------------------ protocols
def schedule_from_protocol(protocol: Any, variant: int = 0, *, quick: bool = False,
                           settle_scale: float = 1.0, publish_mode: str = "on_change",
                           refresh_period_s: float = 0.5) -> Schedule:
    """The messages that play one variant of a protocol (see the module docstring).

    Args:
        protocol: a protocol name (``"history"``), a path to a protocol YAML file, or a
            :class:`~xbridge_ros.core.protocols.ProtocolSpec`.
        variant: index of the sweep variant (0 .. n_variants - 1).
        quick: use the protocol's reduced ``quick`` form (only when loading by name/path).
        settle_scale: factor (> 0) on the settling holds (``expand(scale=)``).
        publish_mode: ``"on_change"`` (a topic only when its value changes, plus
            refreshes) or ``"every_step"`` (both topics at every step).
        refresh_period_s: in ``on_change`` mode, the longest time without a message on
            a topic, s (0 = no refresh); re-sends the held value at the first step
            at least this long after the topic's last message.

    Returns:
        A :class:`Schedule`: row k at ``t_s = k * dt_s``; ``duration_s = n_steps * dt_s``.

    Raises:
        PlayerError: unknown or invalid protocol, variant out of range, bad mode.
    """
    from ..core.protocol_io import ProtocolError
    from ..core.protocols import ProtocolSpec, expand, load_protocol

    if publish_mode not in PUBLISH_MODES:
        raise PlayerError(f"publish_mode={publish_mode!r} must be one of "
                          f"{', '.join(PUBLISH_MODES)}")
    if not (math.isfinite(refresh_period_s) and refresh_period_s >= 0):
        raise PlayerError(f"refresh_period_s={refresh_period_s!r} must be >= 0 s")
    try:  # load_protocol names a missing, unreadable or invalid file in one line
        spec = protocol if isinstance(protocol, ProtocolSpec) else load_protocol(
            protocol, quick=quick)
        exp = expand(spec, scale=settle_scale)
    except (ProtocolError, FileNotFoundError) as exc:
        raise PlayerError(str(exc).splitlines()[0]) from None
    if isinstance(variant, bool) or not isinstance(variant, int) \
            or not 0 <= variant < exp.n_variants:
        raise PlayerError(
            f"variant {variant!r} out of range: protocol {spec.name} has {exp.n_variants} "
            f"variant(s) (0..{exp.n_variants - 1}: {'; '.join(exp.labels[:4])}"
            f"{'; ...' if exp.n_variants > 4 else ''})")
    _, fa, cmd = exp.variant(variant)
    dt = float(exp.dt_s)
    every = publish_mode == "every_step"
    refresh = float(refresh_period_s)
    eps = 1e-9 * dt
    msgs: list[ScheduledMessage] = []
    last_v: dict[str, float] = {}
    last_t: dict[str, float] = {}
    for k, (a, L) in enumerate(zip(fa.tolist(), cmd.tolist())):
        t = k * dt
        for topic, v in (("activation", a), ("length_cmd", L)):
            if (every or topic not in last_v or v != last_v[topic]
                    or (refresh > 0 and t - last_t[topic] >= refresh - eps)):
                msgs.append(ScheduledMessage(t, topic, v))
                last_v[topic], last_t[topic] = v, t
    n = int(exp.n_steps[variant])
    return Schedule(messages=tuple(msgs), duration_s=n * dt,
                    source=f"protocol {spec.name} variant {variant} ({exp.labels[variant]})",
                    initial_length_nm=float(exp.initial_length_nm[variant]), dt_s=dt)


# ----------------------------------------------------------------- recordings
def _pick_channel(types: dict[str, str], suffix: str, override: str, path: Path,
                  truncated: bool) -> str:
    listing = ", ".join(sorted(types)) or ("none; the file is cut short before its first "
                                           "channel" if truncated else "none")
    if override:
        if override not in types:
            raise PlayerError(f"recording {path} has no channel {override!r} "
                              f"(channels: {listing})")
        found = override
    else:
        cands = [t for t in sorted(types) if t.rstrip("/").rsplit("/", 1)[-1] == suffix]
        if not cands:
            raise PlayerError(f"recording {path} has no channel named .../{suffix} "
                              f"(channels: {listing}); set {suffix}_channel")
        if len(cands) > 1:
            raise PlayerError(f"recording {path} has several .../{suffix} channels "
                              f"({', '.join(cands)}); choose one with {suffix}_channel")
        found = cands[0]
    if types[found] != _FLOAT64:
        raise PlayerError(f"channel {found!r} in {path} has type {types[found]}, "
                          f"expected {_FLOAT64}")
    return found


def schedule_from_mcap(path: str | Path, *, activation_channel: str = "",
                       length_cmd_channel: str = "", length_name: str = "length_cmd"
                       ) -> Schedule:
    """The command messages of a recording, with their original relative timing.

    Args:
        path: an ``.mcap`` file or a rosbag2 directory of MCAP files.
        activation_channel: the recording channel to play as ``activation``; empty =
            the one channel whose last name component is ``activation``
            (muscle_node records its resolved subscription names: ``/activation``,
            ``/arm/activation`` under namespace ``/arm``).
        length_cmd_channel: likewise for the length channel (played as ``length_cmd``).
        length_name: last name component the length channel is found by when
            ``length_cmd_channel`` is empty (``mtu_length_cmd`` for an MTU recording).

    Returns:
        A :class:`Schedule`: ``t_s`` = log time minus the first command's log time, s;
        ``duration_s`` runs to the recording's last log time on any channel (the run
        went on after its last command). Every recorded command is played, including
        ones the recording muscle rejected (a consumer rejects them again). A truncated
        recording (killed writer) is played up to its last complete chunk.

    Raises:
        PlayerError: unreadable, corrupt or non-MCAP file, a missing, ambiguous or
            non-Float64 command channel, or no command message at all.
    """
    from ..recording import RecordingError, read_recording

    path = Path(path)
    length_name = length_name or "length_cmd"
    if _needs_rosbags(path):
        return _schedule_from_rosbags(path, activation_channel, length_cmd_channel,
                                      length_name)

    def played(topic: str) -> bool:  # the candidates: only these are decoded and kept
        if topic in (activation_channel, length_cmd_channel):
            return True
        last = topic.rstrip("/").rsplit("/", 1)[-1]
        return (last == "activation" and not activation_channel) or \
            (last == length_name and not length_cmd_channel)

    try:
        # streamed, filtered by channel: memory follows the command count, not the bag
        rec = read_recording(path, topics=played)
    except RecordingError as exc:
        raise PlayerError(str(exc).splitlines()[0]) from None
    except OSError as exc:
        raise PlayerError(f"cannot read recording {path}: {exc.strerror or exc}") from None
    chosen = {"activation": _pick_channel(rec.types, "activation", activation_channel, path,
                                          rec.truncated),
              "length_cmd": _pick_channel(rec.types, length_name, length_cmd_channel, path,
                                          rec.truncated)}
    if chosen["activation"] == chosen["length_cmd"]:
        raise PlayerError(f"activation and length_cmd both map to channel "
                          f"{chosen['activation']!r}")
    merged = []
    for order, topic in enumerate(TOPICS):
        for seq, (t_ns, v) in enumerate(rec.messages[chosen[topic]]):
            merged.append((int(t_ns), order, seq, topic, float(v)))
    if not merged:
        raise PlayerError(f"recording {path} has no messages on {chosen['activation']!r} "
                          f"or {chosen['length_cmd']!r}")
    merged.sort()
    t0 = merged[0][0]
    end = rec.end_ns
    msgs = tuple(ScheduledMessage((t - t0) / 1e9, topic, v) for t, _, _, topic, v in merged)
    note = " (truncated: played up to its last complete chunk)" if rec.truncated else ""
    notes = tuple(f"not decoding channel {topic!r} of {path} ({why}); it is not played"
                  for topic, why in sorted(rec.skipped.items()))
    return Schedule(messages=msgs, duration_s=(end - t0) / 1e9,
                    source=f"recording {path}{note}", channels=chosen, notes=notes)


def _needs_rosbags(path: Path) -> bool:
    """Whether ``path`` is a rosbag2 bag the MCAP reader cannot take: sqlite3 storage, or
    ``compression_mode: message`` (each message's bytes compressed on its own)."""
    if path.suffix == ".db3" and path.is_file():
        return True
    meta = path / "metadata.yaml"
    if not (path.is_dir() and meta.is_file()):
        return False
    import yaml

    try:
        info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        storage = str(info.get("storage_identifier") or "mcap")
        mode = str(info.get("compression_mode") or "").lower()
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return False  # the MCAP reader says what is wrong with it
    return storage != "mcap" or mode == "message"


def _schedule_from_rosbags(path: Path, activation_channel: str, length_cmd_channel: str,
                           length_name: str) -> Schedule:
    """:func:`schedule_from_mcap` of a sqlite3 or message-compressed rosbag2 bag, read with
    the rosbags package (a ``.db3`` file: its bag directory)."""
    from ..recording import RecordingError
    from ..recording.cdr import decode_float64

    try:
        from rosbags.rosbag2 import Reader
    except ImportError:
        raise PlayerError(f"bag {path} is a sqlite3 or message-compressed rosbag2 bag: "
                          f"reading it needs the Python package rosbags (pip install "
                          f"rosbags; xbridge_ros's extra ros)") from None
    bag = path.parent if path.suffix == ".db3" else path
    try:
        with Reader(bag) as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
            chosen = {"activation": _pick_channel(types, "activation", activation_channel,
                                                  path, False),
                      "length_cmd": _pick_channel(types, length_name, length_cmd_channel,
                                                  path, False)}
            if chosen["activation"] == chosen["length_cmd"]:
                raise PlayerError(f"activation and length_cmd both map to channel "
                                  f"{chosen['activation']!r}")
            topic_of = {v: k for k, v in chosen.items()}
            order = {t: i for i, t in enumerate(TOPICS)}
            conns = [c for c in reader.connections if c.topic in topic_of]
            merged = []
            for seq, (conn, t_ns, raw) in enumerate(reader.messages(connections=conns)):
                topic = topic_of[conn.topic]
                merged.append((int(t_ns), order[topic], seq, topic,
                               decode_float64(bytes(raw))))
            end = reader.end_time - 1 if reader.message_count else -1  # exclusive end
    except PlayerError:
        raise
    except RecordingError as exc:  # a message that is no Float64 CDR
        raise PlayerError(f"bag {path}: {str(exc).splitlines()[0]}") from None
    except Exception as exc:  # rosbags' ReaderError and kin: one line
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise PlayerError(f"cannot read bag {path}: {text}") from None
    if not merged:
        raise PlayerError(f"recording {path} has no messages on {chosen['activation']!r} "
                          f"or {chosen['length_cmd']!r}")
    merged.sort()
    t0 = merged[0][0]
    msgs = tuple(ScheduledMessage((t - t0) / 1e9, topic, v) for t, _, _, topic, v in merged)
    return Schedule(messages=msgs, duration_s=(max(end, merged[-1][0]) - t0) / 1e9,
                    source=f"recording {path}", channels=chosen)


# ----------------------------------------------------------------------- node
#: The player's parameters (all read-only): the one table for the declarations and the docs.
PARAMETERS: dict[str, ParameterSpec] = table([
    ParameterSpec(
        'protocol', '',
        'protocol to play: a name in config/protocols or a YAML path; empty = use mcap_path',
        constraints='exactly one of protocol, mcap_path'),
    ParameterSpec(
        'variant', 0,
        'variant (sweep cell) of the protocol, index',
        range=(0, 100000),
        constraints="< the protocol's number of variants"),
    ParameterSpec(
        'quick', False,
        "play the protocol's reduced 'quick' form"),
    ParameterSpec(
        'settle_scale', 1.0,
        "factor on the protocol's settling holds",
        range=(0.001, 100.0)),
    ParameterSpec(
        'publish_mode', 'on_change',
        'protocols: on_change (a topic when its value changes, plus refreshes) or every_step (both'
        ' topics every step)',
        constraints=" | ".join(PUBLISH_MODES)),
    ParameterSpec(
        'refresh_period_s', 0.5,
        'on_change: longest time without a message on a topic, s (source time; 0 = never refresh)',
        range=(0.0, 3600.0)),
    ParameterSpec(
        'mcap_path', '',
        'recording (.mcap file or rosbag2 directory) whose command channels to replay; empty = use'
        ' protocol',
        constraints='exactly one of protocol, mcap_path'),
    ParameterSpec(
        'activation_channel', '',
        'recording channel played as activation; empty = the one ending in /activation'),
    ParameterSpec(
        'length_cmd_channel', '',
        'recording channel played as the length command; empty = the one ending in '
        "/<length_topic's last name>"),
    ParameterSpec(
        'length_topic', 'length_cmd',
        "topic the length channel is published on (relative name; mtu_length_cmd for muscle_node's"
        ' mode mtu)',
        constraints='a topic name'),
    ParameterSpec(
        'length_scale', 1.0,
        'published length = length_scale * source length + length_offset; (output unit) per source'
        ' unit, i.e. per nm for protocols (1e-9: nm -> m)',
        range=(-1000000000000.0, 1000000000000.0),
        constraints='!= 0'),
    ParameterSpec(
        'length_offset', 0.0,
        'added to the scaled length, output unit',
        range=(-1000000000000.0, 1000000000000.0)),
    ParameterSpec(
        'rate_factor', 1.0,
        'playback speed: 2.0 plays twice as fast (source time / node clock time)',
        range=(0.001, 10000.0)),
    ParameterSpec(
        'loop', False,
        'repeat the schedule until stopped (SIGINT/SIGTERM)'),
    ParameterSpec(
        'start_delay_s', 0.2,
        'node-clock time between the subscribers being there (or the wait timing out) and the '
        'first message, s',
        range=(0.0, 3600.0)),
    ParameterSpec(
        'wait_for_subscribers', 1,
        'start only once each topic has this many matched subscriptions (0 = do not wait)',
        range=(0, 1000)),
    ParameterSpec(
        'wait_for_nodes', [],
        'start only once each of these nodes (fully qualified names, e.g. /arm/muscle) '
        'subscribes to both topics; empty = count any subscriber (wait_for_subscribers)',
        constraints='fully qualified node names'),
    ParameterSpec(
        'subscriber_timeout_s', 10.0,
        'longest wait for subscribers (steady clock), s; then play anyway with a warning',
        range=(0.0, 3600.0)),
    ParameterSpec(
        'check_rate_hz', 1000.0,
        'rate of the steady-clock timer that publishes due messages, Hz (a message is sent within '
        'one period of its time)',
        range=(1.0, 20000.0)),
    ParameterSpec(
        'ack_timeout_s', 1.0,
        'when done, longest wait for reliable subscribers to acknowledge the last messages before '
        'exiting (steady clock), s',
        range=(0.0, 60.0)),
    ParameterSpec(
        'qos_depth', 100,
        'history depth (KEEP_LAST) of both topics, messages',
        range=(1, 100000)),
    ParameterSpec(
        'qos_reliability', 'reliable',
        'reliability of both topics',
        constraints='reliable | best_effort'),
    ParameterSpec(
        'stamped_lead_s', 0.0,
        '0 = publish std_msgs/Float64 commands when due; > 0 = publish them as stamped '
        'commands (sensor_msgs/JointState on muscle_commands, names activation and the '
        'length topic, prefixed by stamped_muscle), each sent when due and stamped this '
        'much later (the node-clock time it is for): muscle_node applies it at the stamp, '
        'so arrival jitter below the lead changes nothing, s', range=(0.0, 10.0)),
    ParameterSpec(
        'stamped_muscle', '',
        'with stamped_lead_s: the muscle name the entries are for (a muscle_node with '
        'muscles); empty = a muscle_node without muscles', constraints='a muscle name or empty'),
])


class ProtocolPlayer:
    """The player node: plays a :class:`Schedule` on the node clock.

    Holds an :class:`rclpy.node.Node` (attribute ``node``, name ``protocol_player``)
    rather than subclassing it, so this module imports without rclpy.

    Args:
        schedule: play this instead of the one the parameters describe (tests,
            library use); ``None`` = build it from ``protocol`` / ``mcap_path``.
        destroy_on_error: destroy the node before raising PlayerError.
        **kwargs: passed to :class:`rclpy.node.Node` (``context``, ``namespace``,
            ``cli_args``, ``parameter_overrides``, ...).

    Raises:
        PlayerError: invalid parameters or an unplayable source (the node is destroyed).
    """

    def __init__(self, schedule: Schedule | None = None, *, destroy_on_error: bool = True,
                 **kwargs: Any) -> None:
        from rclpy.node import Node

        self.node = Node(NODE_NAME, **kwargs)
        try:
            self._setup(schedule)
        except PlayerError:
            if destroy_on_error:
                self.node.destroy_node()
            raise

    def _setup(self, schedule: Schedule | None) -> None:
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        v = declare_parameters(self.node, PARAMETERS.values(), PlayerError)
        unknown = undeclared_overrides(self.node, ("use_sim_time",))
        if unknown:
            self.node.get_logger().warning(
                f"ignoring unknown parameter(s) {', '.join(unknown)} (not parameters of "
                f"protocol_player; a typo? see docs/protocol_player.md)")
        if schedule is None:
            schedule = self._load(v)
        for note in schedule.notes:
            self.node.get_logger().warning(note)
        if not schedule.messages:
            raise PlayerError(f"{schedule.source}: nothing to play")
        self.loop = bool(v["loop"])
        if self.loop and not schedule.duration_s > 0:
            raise PlayerError(f"{schedule.source}: cannot loop a schedule of zero duration")
        reliability = {"reliable": ReliabilityPolicy.RELIABLE,
                       "best_effort": ReliabilityPolicy.BEST_EFFORT}.get(v["qos_reliability"])
        if reliability is None:
            raise PlayerError(f"parameter qos_reliability={v['qos_reliability']!r} must be "
                              "reliable or best_effort")
        self.schedule = schedule
        self.rate_factor = float(v["rate_factor"])
        self._start_delay_ns = int(round(float(v["start_delay_s"]) * 1e9))
        self._want_subs = int(v["wait_for_subscribers"])
        self._want_nodes = tuple(str(n) for n in v["wait_for_nodes"])
        for name in self._want_nodes:
            if not name.startswith("/") or name.endswith("/") or " " in name:
                raise PlayerError(f"parameter wait_for_nodes: {name!r} is not a fully "
                                  f"qualified node name (e.g. /arm/muscle)")
        self._sub_timeout_s = float(v["subscriber_timeout_s"])
        self.ack_timeout_s = float(v["ack_timeout_s"])
        self.acked: bool | None = None
        #: Stamped messages the muscle said it rejected (``muscle_commands/rejected``) and
        #: the first reason it gave.
        self.rejected = 0
        self.first_rejection = ""
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(v["qos_depth"]),
                         reliability=reliability, durability=DurabilityPolicy.VOLATILE)
        self.length_topic = str(v["length_topic"])
        scale, offset = float(v["length_scale"]), float(v["length_offset"])
        if scale == 0:
            raise PlayerError("parameter length_scale must not be 0")
        self.length_scale, self.length_offset = scale, offset
        self._lead_ns = int(round(float(v["stamped_lead_s"]) * 1e9))
        self._stamped_pub = None
        if self._lead_ns:
            from sensor_msgs.msg import JointState

            prefix = f"{v['stamped_muscle']}/" if v["stamped_muscle"] else ""
            self._stamped_names = {"activation": prefix + "activation",
                                   "length_cmd": prefix + self.length_topic}
            from std_msgs.msg import String

            self._JointState = JointState
            self._stamped_pub = self.node.create_publisher(JointState, "muscle_commands", qos)
            # muscle_node says why it rejected a stamped message here (one per message)
            self._rejected_sub = self.node.create_subscription(
                String, "muscle_commands/rejected", self._on_rejected,
                QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        try:
            self._pubs = {t: self.node.create_publisher(
                Float64, self.length_topic if t == "length_cmd" else t, qos) for t in TOPICS}
        except Exception as exc:  # rclpy's InvalidTopicNameException and kin
            raise PlayerError(f"parameter length_topic={self.length_topic!r}: "
                              f"{str(exc).splitlines()[0]}") from None
        #: The payload of each schedule message (the length map applied), in order.
        self.payloads = tuple(scaled_value(m, scale, offset) for m in schedule.messages)
        self._Float64 = Float64
        self._clock = self.node.get_clock()
        # Source-time offsets in integer ns so that long loops do not drift.
        self._offsets_ns = [int(round(m.t_s * 1e9)) for m in schedule.messages]
        self._duration_ns = int(round(schedule.duration_s * 1e9))
        self.state = "waiting"  # waiting -> delay -> playing -> done
        self.sent = dict.fromkeys(TOPICS, 0)
        self.cycles = 0
        self.max_late_ns = 0
        self.clock_jumps_back = 0
        self._index = 0
        self._wait_start = time.monotonic()
        self._wall_start: float | None = None
        self._wall_end: float | None = None
        self._delay_start_ns: int | None = None
        self._anchor_ns = 0
        self._last_now = 0
        self._end_ns: int | None = None
        self._timer = self.node.create_timer(
            1.0 / float(v["check_rate_hz"]), self._on_timer,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        s = schedule
        mapped = not (self.length_topic == "length_cmd" and scale == 1.0 and offset == 0.0)
        extra = ""
        if s.initial_length_nm is not None:
            extra = (f"; protocol initial length {s.initial_length_nm:g} nm"
                     + (f" (published as {scale * s.initial_length_nm + offset:g})" if mapped
                        else " (muscle_node's initial_length_nm should match)"))
        if mapped:
            extra += (f"; length channel on {self.length_topic} as {scale:g} * value + "
                      f"{offset:g}")
        chans = (" from " + ", ".join(f"{c} -> {t}" for t, c in s.channels.items())
                 if s.channels else "")
        self.node.get_logger().info(
            f"playing {s.source}{chans}: {len(s)} messages (activation "
            f"{s.count('activation')}, {self.length_topic} {s.count('length_cmd')}) over "
            f"{s.duration_s:g} s at rate_factor {self.rate_factor:g} "
            f"({s.duration_s / self.rate_factor:g} s node clock)"
            f"{', looping' if self.loop else ''}; waiting for "
            + (f"node(s) {', '.join(self._want_nodes)}" if self._want_nodes else
               f"{self._want_subs} subscriber(s) per topic")
            + f", then {v['start_delay_s']:g} s{extra}")

    def _load(self, v: dict[str, Any]) -> Schedule:
        if bool(v["protocol"]) == bool(v["mcap_path"]):
            raise PlayerError("set exactly one of the parameters protocol (a name: "
                              "demo, history, ...) or mcap_path (a recording)")
        if v["protocol"]:
            return schedule_from_protocol(
                v["protocol"], int(v["variant"]), quick=bool(v["quick"]),
                settle_scale=float(v["settle_scale"]), publish_mode=v["publish_mode"],
                refresh_period_s=float(v["refresh_period_s"]))
        return schedule_from_mcap(v["mcap_path"], activation_channel=v["activation_channel"],
                                  length_cmd_channel=v["length_cmd_channel"],
                                  length_name=str(v["length_topic"]).rstrip("/")
                                  .rsplit("/", 1)[-1])

    def _on_rejected(self, msg: Any) -> None:
        if not self.rejected:
            self.first_rejection = msg.data
        self.rejected += 1

    @property
    def stamped(self) -> bool:
        """Whether the commands go out as stamped ``muscle_commands`` (``stamped_lead_s``)."""
        return self._stamped_pub is not None

    @property
    def failed(self) -> str:
        """Why the run failed although it was played ("" if it did not): the muscle
        rejected stamped commands."""
        if not self.rejected:
            return ""
        total = sum(self.sent.values())
        return (f"the muscle rejected {self.rejected} of the {total} stamped command "
                f"messages sent (first: {self.first_rejection})")

    @property
    def done(self) -> bool:
        """True once the (non-looping) schedule has been played to its end."""
        return self.state == "done"

    # ------------------------------------------------------------------ timer
    def _on_timer(self) -> None:
        if self.state == "done":
            return
        if self.state == "waiting":
            waited = time.monotonic() - self._wait_start
            if self._want_nodes:
                missing = self.missing_nodes()
                if missing:
                    if waited < self._sub_timeout_s:
                        return
                    self.node.get_logger().warning(
                        f"after {waited:.1f} s {', '.join(missing)} do(es) not subscribe to "
                        f"both topics; playing anyway")
            else:
                counts = ([self._stamped_pub.get_subscription_count()] if self._stamped_pub
                          else [p.get_subscription_count() for p in self._pubs.values()])
                if min(counts) < self._want_subs:
                    if waited < self._sub_timeout_s:
                        return
                    self.node.get_logger().warning(
                        f"after {waited:.1f} s only {min(counts)} of {self._want_subs} "
                        f"subscriber(s) per topic; playing anyway")
            self.state = "delay"
        now = self._clock.now().nanoseconds
        if now == 0:  # sim time before the first /clock message: nothing can be timed
            return
        if self.state == "delay":
            if self._delay_start_ns is None:
                self._delay_start_ns = now
            if now - self._delay_start_ns < self._start_delay_ns:
                return
            self.state = "playing"
            self._anchor_ns = self._last_now = now
            self._wall_start = time.monotonic()
        if now < self._last_now:  # e.g. a simulator restart: keep the position reached
            self.clock_jumps_back += 1
            self._anchor_ns += now - self._last_now
            self.node.get_logger().warning(
                f"clock went backwards to {now} ns; continuing from the position reached")
        self._last_now = now
        self._play_due(now)

    def missing_nodes(self) -> list[str]:
        """The ``wait_for_nodes`` that do not (yet) subscribe to every published topic."""
        subscribed: list[set[str]] = []
        for p in [self._stamped_pub] if self._stamped_pub else self._pubs.values():
            names = set()
            for info in self.node.get_subscriptions_info_by_topic(p.topic_name):
                ns = info.node_namespace.rstrip("/")
                names.add(f"{ns}/{info.node_name}")
            subscribed.append(names)
        return [n for n in self._want_nodes if not all(n in s for s in subscribed)]

    def _play_due(self, now: int) -> None:
        elapsed = (now - self._anchor_ns) * self.rate_factor  # source ns into the run
        base = self.cycles * self._duration_ns
        offsets, msgs = self._offsets_ns, self.schedule.messages
        while True:
            if self._index == len(msgs):
                if elapsed < base + self._duration_ns:
                    return
                if not self.loop:
                    self._finish(now)
                    return
                self.cycles += 1
                base += self._duration_ns
                self._index = 0
                continue
            due = base + offsets[self._index]
            if due > elapsed:
                return
            m = msgs[self._index]
            if self._stamped_pub is not None:  # for lead_s after it is sent
                t_ns = self._anchor_ns + self._lead_ns + int(due / self.rate_factor)
                js = self._JointState(name=[self._stamped_names[m.topic]],
                                      position=[float(self.payloads[self._index])])
                js.header.stamp.sec, js.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
                self._stamped_pub.publish(js)
            else:
                self._pubs[m.topic].publish(self._Float64(data=self.payloads[self._index]))
            self.sent[m.topic] += 1
            self.max_late_ns = max(self.max_late_ns, int((elapsed - due) / self.rate_factor))
            self._index += 1

    def _finish(self, now: int) -> None:
        self.cycles += 1
        self.state = "done"
        self._end_ns = now
        self._wall_end = time.monotonic()
        self._timer.cancel()

    # -------------------------------------------------------------- shutdown
    def summary(self) -> str:
        """One line: messages sent, cycles, node-clock and wall durations, lateness."""
        end_ns = self._end_ns if self._end_ns is not None else self._last_now
        played = (end_ns - self._anchor_ns) / 1e9 if self._wall_start is not None else 0.0
        wall_end = self._wall_end if self._wall_end is not None else time.monotonic()
        wall = wall_end - self._wall_start if self._wall_start is not None else 0.0
        total = sum(self.sent.values())
        status = "done" if self.done else f"stopped ({self.state})"
        return (f"summary: {status}: sent {total} messages (activation "
                f"{self.sent['activation']}, {self.length_topic} {self.sent['length_cmd']}), "
                f"cycles={self.cycles}, duration_s={played:.3f} (node clock), "
                f"wall_s={wall:.3f}, rate_factor={self.rate_factor:g}, "
                f"max_late_ms={self.max_late_ns / 1e6:.2f}, "
                f"clock_jumps_back={self.clock_jumps_back}, "
                f"acked={'n/a' if self.acked is None else str(self.acked).lower()}"
                + (f", rejected={self.rejected}" if self.stamped else ""))

    def flush(self, timeout_s: float = 1.0) -> bool:
        """Wait until reliable subscribers acknowledged every message (True if all did)."""
        from rclpy.duration import Duration

        ok, end = True, time.monotonic() + timeout_s
        for p in [self._stamped_pub] if self._stamped_pub else self._pubs.values():
            left = max(0.0, end - time.monotonic())
            ok = p.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and ok
        self.acked = ok
        return ok

    def settle_rejections(self, timeout_s: float = REJECTION_SETTLE_S) -> None:
        """Stamped mode, after :meth:`flush`: spin the node's executor for ``timeout_s`` so
        that the muscle's rejections of the last messages arrive (the node rejects a
        message when its executor takes it, after the DDS acknowledgement)."""
        executor = self.node.executor
        if not self.stamped or executor is None:
            return
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            executor.spin_once(timeout_sec=min(left, 0.05))

    def destroy(self) -> None:
        """Destroy the node."""
        self.node.destroy_node()


#: Longest time the spin loop blocks without checking for a stop signal, s.
STOP_POLL_S = 0.1


def main(args: list[str] | None = None) -> int:
    """Entry point of ``protocol_player``: play, log a summary, exit.

    Returns 0 when the schedule was played (or a looping / running player was stopped
    by SIGINT or SIGTERM), 1 when it was played but the muscle rejected stamped commands
    (``muscle_commands/rejected``; one line on stderr), 2 for bad parameters or an
    unplayable source (one line on stderr, no traceback). Signal handling as in
    muscle_node: the handlers only set a flag; a second signal exits at once (shell:
    :func:`xbridge_ros.ros.node_process.run_node`).
    """
    from rclpy.executors import SingleThreadedExecutor

    from .node_process import run_node

    players: list[ProtocolPlayer] = []

    def make() -> ProtocolPlayer:
        players.append(ProtocolPlayer(destroy_on_error=False))
        return players[-1]

    def wait_acked(player: ProtocolPlayer) -> None:
        if player.done and not player.flush(player.ack_timeout_s):
            player.node.get_logger().info(
                f"not every reliable subscriber acknowledged the last messages within "
                f"ack_timeout_s={player.ack_timeout_s:g} s (DDS acknowledges on its heartbeat, "
                f"so the data has usually arrived)")
        if player.done:
            player.settle_rejections()

    def log_summary(player: ProtocolPlayer) -> None:
        print(f"[{NODE_NAME}] {player.node.get_fully_qualified_name()} {player.summary()}",
              file=sys.stderr, flush=True)
        if player.failed:
            print(f"[{NODE_NAME}] error: {player.failed}", file=sys.stderr, flush=True)

    code = run_node(NODE_NAME, make,
                    (PlayerError,), args=args,
                    ros_node=lambda player: player.node,
                    make_executor=lambda player: SingleThreadedExecutor(),
                    destroy=lambda player: player.destroy(), poll_s=STOP_POLL_S,
                    keep_spinning=lambda player: not player.done,
                    after_spin=wait_acked, on_exit=log_summary)
    if code == 0 and players and players[0].failed:
        return 1
    return code


if __name__ == "__main__":
    sys.exit(main())
