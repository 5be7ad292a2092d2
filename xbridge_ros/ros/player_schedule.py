"""The ROS-free half of protocol_player: the schedules it plays.

:func:`schedule_from_protocol` (a named protocol of ``config/protocols`` or a protocol
YAML) and :func:`schedule_from_mcap` (the command channels of an MCAP recording, a
rosbag2 directory or a foreign bag) turn a source into a :class:`Schedule`, a
time-ordered list of ``(t_s, topic, value)`` (:class:`ScheduledMessage`) with ``t_s`` in
source seconds from the start: exactly the message sequence one cycle of the player
publishes. :func:`held_values` and :func:`scaled_value` read a schedule as a muscle
holds it and as the player publishes it. Importable without rclpy; the node that plays
a schedule is :mod:`xbridge_ros.ros.protocol_player` (which re-exports all of these).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

__all__ = [
    "PUBLISH_MODES", "TOPICS", "PlayerError", "Schedule", "ScheduledMessage",
    "held_values", "scaled_value", "schedule_from_mcap", "schedule_from_protocol",
]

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
