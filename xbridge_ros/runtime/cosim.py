"""The co-simulation step protocol, muscle side and wire format (no rclpy).

A simulator drives a muscle loop one stamped request at a time (docs/cosim.md):

* a **start** request (stamp t0, no names) resets every muscle to rest and anchors the
  model time at t0; the reply is the rest state stamped t0;
* a **step** request (stamp t_end, names ``<muscle>/<command>`` or, for a node without
  ``muscles``, ``<command>``, values in ``position``) holds those commands (the others
  keep their held values) and runs exactly the model steps from the model time up to
  t_end; the reply is the state and afferents of every muscle stamped t_end.

:class:`CosimSession` decides what a request does (:meth:`CosimSession.decide`) and
refuses a bad one with :class:`CosimRefused` (one line): unknown names, a value a muscle
refuses, a stamp before the model time (out of order), a stamp that is not a whole number
of model steps after it, more than ``max_steps`` steps, a step before a start (a
restarted muscle node has no session). A request stamped exactly the model time is a
**duplicate** (a re-sent request whose reply was lost): it runs nothing and gets the
last reply again.

:func:`decode_joint_state` reads the CDR bytes of a ``sensor_msgs/msg/JointState`` (any
publisher's: little or big endian), so the muscle node takes requests without building
a message object.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from .commands import CommandRejected
from .loop import MuscleLoop

#: Prefix of ``header.frame_id`` in the reply to a refused request (the rest is why).
REFUSED_PREFIX = "refused: "
#: Tolerance of the whole-number-of-steps check, in steps.
STEP_TOLERANCE = 1e-6


class CosimRefused(ValueError):
    """A co-simulation request was refused; the message (one line) says why."""


class CosimDecodeError(ValueError):
    """The bytes are not a CDR ``sensor_msgs/msg/JointState``."""


@dataclass(frozen=True)
class JointStateData:
    """The fields of a JointState (times in ns, arrays as tuples of float)."""

    stamp_ns: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def decode_joint_state(data: bytes) -> JointStateData:
    """The JointState in CDR bytes (4-byte encapsulation header, XCDR1 plain layout).

    Raises :class:`CosimDecodeError` for bytes that are not one."""
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise CosimDecodeError("not a CDR-encoded message (bad encapsulation header)")
    e = "<" if data[1] == 1 else ">"
    mv = memoryview(data)[4:]
    n_bytes = len(mv)
    pos = 0

    def need(k: int) -> None:
        if pos + k > n_bytes:
            raise CosimDecodeError("truncated JointState")

    def u32() -> int:
        nonlocal pos
        pos += -pos % 4
        need(4)
        (v,) = struct.unpack_from(e + "I", mv, pos)
        pos += 4
        return v

    def string() -> str:
        nonlocal pos
        n = u32()
        need(n)
        if n == 0:
            raise CosimDecodeError("bad string in JointState")
        s = bytes(mv[pos:pos + n - 1]).decode("utf-8", "replace")
        pos += n
        return s

    def doubles() -> tuple[float, ...]:
        nonlocal pos
        n = u32()
        if n == 0:
            return ()
        pos += -pos % 8
        need(8 * n)
        v = struct.unpack_from(f"{e}{n}d", mv, pos)
        pos += 8 * n
        return v

    need(8)
    sec, nsec = struct.unpack_from(e + "iI", mv, 0)
    pos = 8
    frame = string()
    count = u32()
    if count > n_bytes:
        raise CosimDecodeError("bad name count in JointState")
    names = tuple(string() for _ in range(count))
    p, v, f = doubles(), doubles(), doubles()
    return JointStateData(sec * 1_000_000_000 + nsec, frame, names, p, v, f)


class JointStateDecoder:
    """:func:`decode_joint_state` with the layout of the last message kept: a message of
    the same frame_id, names and array sizes (a simulator's requests, step after step) is
    read with two unpacks (its stamp and positions) instead of a parse."""

    def __init__(self) -> None:
        self._layout: tuple | None = None  # (length, header, middle, tail, offset, fmt, msg)

    def decode(self, data: bytes) -> JointStateData:
        """The JointState in ``data`` (raises :class:`CosimDecodeError`)."""
        lay = self._layout
        if lay is not None and len(data) == lay[0] and data[:4] == lay[1]:
            off, fmt, n = lay[4], lay[5], lay[6]
            end = off + 8 * n
            if data[12:off] == lay[2] and data[end:] == lay[3]:
                sec, nsec = struct.unpack_from(lay[7], data, 4)
                m = lay[8]
                return JointStateData(sec * 1_000_000_000 + nsec, m.frame_id, m.name,
                                      struct.unpack_from(fmt, data, off), (), ())
        m = decode_joint_state(data)
        self._layout = None
        if m.position and not m.velocity and not m.effort:
            # the positions are the last 8 n bytes before the two empty sequences' counts
            n = len(m.position)
            off = len(data) - 8 - 8 * n
            e = "<" if data[1] == 1 else ">"
            if struct.unpack_from(f"{e}{n}d", data, off) == m.position:
                self._layout = (len(data), bytes(data[:4]), bytes(data[12:off]),
                                bytes(data[off + 8 * n:]), off, f"{e}{n}d", n, e + "iI", m)
        return m


@dataclass(frozen=True)
class Decision:
    """What a request does.

    Attributes:
        kind: ``start``, ``step`` or ``duplicate``.
        t_ns: the request's stamp, ns.
        n_steps: model steps to run (``step``), else 0.
        commands: ((muscle index, command topic, value), ...) to hold before the steps.
    """

    kind: str
    t_ns: int
    n_steps: int = 0
    commands: tuple[tuple[int, str, float], ...] = ()


class CosimSession:
    """The muscle side of the step protocol over one :class:`MuscleLoop` (module doc).

    Args:
        loop: the muscles (its scheduler keeps the model time; its anchor offset is set
            to 0: the model time is the simulator's).
        max_steps: the most model steps one request may run.
    """

    def __init__(self, loop: MuscleLoop, max_steps: int) -> None:
        self.loop = loop
        self.max_steps = int(max_steps)
        loop.scheduler.anchor_offset_ns = 0
        #: entry name -> (muscle index, command topic)
        self.names: dict[str, tuple[int, str]] = {}
        #: (muscle index, command topic) -> the driver command name it sets
        self.spec_names: dict[tuple[int, str], str] = {}
        for i, m in enumerate(loop.muscles):
            for topic in m.commands.topics:
                self.names[f"{m.name}/{topic}" if m.name else topic] = (i, topic)
                self.spec_names[(i, topic)] = m.commands.spec(topic).name
        self.dt_ns = loop.dt_s * 1e9
        #: Requests handled: starts, steps, duplicates, refused.
        self.counts = {"start": 0, "step": 0, "duplicate": 0, "refused": 0}

    @property
    def started(self) -> bool:
        """Whether a start request anchored the model time."""
        return self.loop.scheduler.t0_ns is not None

    @property
    def model_time_ns(self) -> int | None:
        """The model time (the stamp of the last reply), ns; None before a start."""
        return self.loop.scheduler.model_time_ns

    def decide(self, t_ns: int, names: Sequence[str], values: Sequence[float]) -> Decision:
        """What the request (stamp ``t_ns``, command names and values) does; raises
        :class:`CosimRefused` (and counts it) if it is refused."""
        try:
            d = self._decide(int(t_ns), names, values)
        except CosimRefused:
            self.counts["refused"] += 1
            raise
        self.counts[d.kind] += 1
        return d

    def _decide(self, t_ns: int, names: Sequence[str], values: Sequence[float]) -> Decision:
        sched = self.loop.scheduler
        model = self.model_time_ns
        if not names:
            if model is not None and t_ns == model and sched.consumed == 0:
                return Decision("duplicate", t_ns)  # a re-sent start
            return Decision("start", t_ns)
        if model is None:
            raise CosimRefused("no session: send a start request (its stamp t0, no names) "
                               "first (a muscle node that restarted has forgotten the "
                               "session)")
        if len(values) < len(names):
            raise CosimRefused(f"{len(names)} names but {len(values)} positions")
        commands = []
        for name, value in zip(names, values):
            target = self.names.get(name)
            if target is None:
                raise CosimRefused(f"unknown command {name!r} (this node's commands: "
                                   f"{', '.join(sorted(self.names))})")
            i, topic = target
            try:
                self.loop.muscles[i].commands.check(topic, value)
            except CommandRejected as exc:
                m = self.loop.muscles[i]
                raise CosimRefused(f"{'muscle ' + m.name + ': ' if m.name else ''}{exc}") \
                    from None
            commands.append((i, topic, float(value)))
        if t_ns == model:
            if sched.consumed == 0:
                raise CosimRefused(f"step stamped {t_ns} ns = the start time: a step must "
                                   f"end after it")
            return Decision("duplicate", t_ns)
        if t_ns < model:
            raise CosimRefused(f"stamp {t_ns} ns is before the model time {model} ns (out "
                               f"of order, or a late duplicate)")
        ratio = (t_ns - model) / self.dt_ns
        n = round(ratio)
        if abs(ratio - n) > STEP_TOLERANCE:
            raise CosimRefused(f"stamp {t_ns} ns is {ratio:.6g} model steps of "
                               f"{self.loop.dt_s:g} s after the model time {model} ns, not a "
                               f"whole number")
        if n > self.max_steps:
            raise CosimRefused(f"stamp {t_ns} ns is {n} model steps ahead (more than "
                               f"max_catchup_steps={self.max_steps})")
        return Decision("step", t_ns, n, tuple(commands))

    def start(self, t_ns: int) -> None:
        """Every muscle to rest, the model time anchored at ``t_ns`` (0 allowed)."""
        loop = self.loop
        loop.reset()
        sched = loop.scheduler
        # anchored at t_ns itself (the scheduler's reset() takes 0 for "not yet")
        sched.t0_ns = int(t_ns)
        sched._last_ns = int(t_ns)

    def rest_outputs(self) -> Any:
        """The outputs of the rest state (the start reply's values)."""
        steps = self.loop._steps  # the loop's stepping object: its last (rest) outputs
        last = steps.last()
        return None if last is None else steps.published(last)


def nan_list(n: int) -> list[float]:
    """n NaNs (the not-applicable entries of a reply)."""
    return [math.nan] * n
