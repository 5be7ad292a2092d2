"""ROS-free timing and command logic of the muscle node (no rclpy import).

:class:`StepScheduler` decides how many model steps a timer tick must run so that
the model keeps pace with a clock; :class:`CommandHolder` validates and holds
the latest good activation and length commands (length mode), and
:class:`CommandSet` every named command of any mode (:class:`CommandSpec`);
:class:`ThrottledReporter` limits how often a repeated warning is emitted while
counting what it suppressed;
:class:`TickRecord` describes the steps one tick applied (for recording/replay).

Times are integer nanoseconds of whatever clock the caller uses (the node's
clock: wall time, or ``/clock`` under ``use_sim_time``); ``dt_s`` is in seconds.

Scheduling rule (``StepScheduler.plan``): the first non-zero clock reading, less
``anchor_offset_ns``, is the anchor ``t0`` (that tick runs no step; the node offsets
the anchor by half a step on the wall clock, so that tick jitter of up to half a step
changes no tick's step count; under sim time the offset is 0). At clock time ``t`` the
number of steps that should have run since the anchor is
``target = floor((t - t0) / dt + 1e-9)``; the tick runs
``target - consumed`` steps, where ``consumed`` counts the steps run and skipped
since the anchor. At most ``max_catchup_steps`` run in one tick; the excess is
*skipped* (counted in ``skipped_total`` and reported), which is equivalent to
moving the anchor forward by the skipped steps times dt. A clock that goes
backwards re-anchors at the new reading (counted in ``clock_jumps_back``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

#: Tolerance of the floor in the step count (steps), so that a clock reading
#: exactly on a step boundary counts that step despite float rounding.
STEP_EPSILON = 1e-9


@dataclass(frozen=True)
class TickPlan:
    """What one timer tick must do.

    Attributes:
        n_steps: model steps to run now (0 .. max_catchup_steps).
        skipped: steps that were due but are dropped by the catch-up bound.
        anchored: True if this tick (re)anchored the schedule.
        jumped_back: True if the clock went backwards since the last tick.
    """

    n_steps: int
    skipped: int = 0
    anchored: bool = False
    jumped_back: bool = False


#: TickPlan(n) for small n, shared by every tick that runs n steps and skips none.
_PLANS = tuple(TickPlan(n) for n in range(16))


@dataclass(frozen=True)
class TickRecord:
    """The steps one tick applied, enough to replay them exactly.

    Attributes:
        first_step_index: index of the first step of this tick, counted from 0
            after the start or the last reset (equals the model's step count
            before the tick).
        n_steps: number of consecutive steps run, each of length dt_s.
        f_act: activation used by every one of these steps (fraction 0..1).
        cmd_length_nm: length command used by every one of these steps, nm.
        reset_flag: 1 if the model was reset just before these steps (the
            first record after start-up or after ``~/reset``), else 0.
        clock_ns: node clock time of the tick, ns.
        commands: every command the steps used, keyed by
            :class:`~xbridge_ros.core.driver.MuscleDriver` command name
            (``activation``, ``calcium_M`` (mol/L), ``length_cmd_nm`` (nm),
            ``mtu_length_m`` (m), ``force_cmd`` (N, or N m^-2 when the node's area is 0),
            ``gamma_dynamic``, ``gamma_static``); ``f_act`` / ``cmd_length_nm`` are NaN
            in modes without an activation / length command.
    """

    first_step_index: int
    n_steps: int
    f_act: float
    cmd_length_nm: float
    reset_flag: int
    clock_ns: int
    commands: Mapping[str, float] = field(default_factory=dict)


class StepScheduler:
    """Steps due per tick so that model time follows a clock (see the module doc).

    Args:
        dt_s: model time step, s (> 0).
        max_catchup_steps: the most steps one tick may run (>= 1).
        anchor_offset_ns: the anchor lies this long before the reading that anchors,
            ns (>= 0). With ticks every dt on a clock of arbitrary phase, dt / 2 puts
            the step boundaries midway between ticks, so that a tick that comes a
            little early or late still runs its one step (with 0, a tick a hair early
            runs none and publishes nothing, and the next runs two).
    """

    def __init__(self, dt_s: float, max_catchup_steps: int,
                 anchor_offset_ns: int = 0) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s={dt_s!r} must be a finite time step > 0 s")
        if int(anchor_offset_ns) < 0:
            raise ValueError(f"anchor_offset_ns={anchor_offset_ns!r} must be >= 0")
        self.anchor_offset_ns = int(anchor_offset_ns)
        self.dt_s = float(dt_s)
        self.max_catchup_steps = self._check_bound(max_catchup_steps)
        self.skipped_total = 0
        self.clock_jumps_back = 0
        self.steps_total = 0
        self.reset()

    @staticmethod
    def _check_bound(n: int) -> int:
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise ValueError(f"max_catchup_steps={n!r} must be an integer >= 1")
        return int(n)

    def set_max_catchup_steps(self, n: int) -> None:
        """Change the per-tick bound (takes effect at the next tick)."""
        self.max_catchup_steps = self._check_bound(n)

    def reset(self, now_ns: int | None = None) -> None:
        """Forget the anchor; anchor at ``now_ns`` if given and non-zero, else at the next tick."""
        self.t0_ns: int | None = None
        self.consumed = 0
        self._last_ns: int | None = None
        if now_ns:
            self.t0_ns = int(now_ns) - self.anchor_offset_ns
            self._last_ns = int(now_ns)

    @property
    def anchored(self) -> bool:
        """True once a non-zero clock reading has anchored the schedule."""
        return self.t0_ns is not None

    def target_steps(self, now_ns: int) -> int:
        """Steps that should have been consumed at clock time now_ns since the anchor."""
        if self.t0_ns is None:
            return 0
        return math.floor((now_ns - self.t0_ns) * 1e-9 / self.dt_s + STEP_EPSILON)

    def plan(self, now_ns: int) -> TickPlan:
        """The steps to run at clock time now_ns (ns); updates the counters.

        A zero reading (sim time before the first ``/clock``) runs nothing and
        does not anchor.
        """
        now_ns = int(now_ns)
        if now_ns == 0 and self.t0_ns is None:
            return TickPlan(0)
        if self.t0_ns is None:
            self._last_ns = now_ns
            self.t0_ns = now_ns - self.anchor_offset_ns
            return TickPlan(0, anchored=True)
        if self._last_ns is not None and now_ns < self._last_ns:
            self.clock_jumps_back += 1
            self._last_ns = now_ns
            self.t0_ns = now_ns - self.anchor_offset_ns
            self.consumed = 0
            return TickPlan(0, anchored=True, jumped_back=True)
        self._last_ns = now_ns
        due = self.target_steps(now_ns) - self.consumed
        if due <= 0:
            return TickPlan(0)
        run = min(due, self.max_catchup_steps)
        skipped = due - run
        self.consumed += due
        self.skipped_total += skipped
        self.steps_total += run
        if skipped == 0 and run < len(_PLANS):
            return _PLANS[run]  # the common plans, built once (a TickPlan is immutable)
        return TickPlan(run, skipped=skipped)


class CommandRejected(ValueError):
    """A command value was refused; the message says what was wrong."""


class CommandHolder:
    """The latest good activation and length commands (held until replaced).

    Args:
        f_act: initial activation (fraction, 0..1).
        length_nm: initial length command, nm.
        length_min_nm: smallest accepted length command, nm.
        length_max_nm: largest accepted length command, nm.

    A rejected value leaves the held value unchanged.
    """

    def __init__(self, f_act: float, length_nm: float, length_min_nm: float,
                 length_max_nm: float) -> None:
        self.set_length_range(length_min_nm, length_max_nm)
        self.f_act = self.check_activation(f_act)
        self.length_nm = self.check_length(length_nm)
        self.rejected_total = 0

    def set_length_range(self, length_min_nm: float, length_max_nm: float) -> None:
        """Change the accepted length range, nm (min > 0 and min < max, both finite)."""
        lo, hi = float(length_min_nm), float(length_max_nm)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(
                f"length command range [{lo!r}, {hi!r}] nm must be finite with 0 < min < max")
        self.length_min_nm, self.length_max_nm = lo, hi

    @staticmethod
    def check_activation(value: float) -> float:
        """The value as a float if it is a valid activation, else raise CommandRejected."""
        v = float(value)
        if not math.isfinite(v):
            raise CommandRejected(f"activation {v!r} is not finite")
        if not 0.0 <= v <= 1.0:
            raise CommandRejected(f"activation {v!r} is outside [0, 1]")
        return v

    def check_length(self, value: float) -> float:
        """The value as a float if it is an accepted length (nm), else raise CommandRejected."""
        v = float(value)
        if not math.isfinite(v):
            raise CommandRejected(f"length_cmd {v!r} nm is not finite")
        if not self.length_min_nm <= v <= self.length_max_nm:
            raise CommandRejected(
                f"length_cmd {v!r} nm is outside the accepted range "
                f"[{self.length_min_nm!r}, {self.length_max_nm!r}] nm "
                f"(parameters length_cmd_min_nm, length_cmd_max_nm)")
        return v

    def set_activation(self, value: float) -> float:
        """Hold a new activation; raises CommandRejected (and counts it) if invalid."""
        try:
            self.f_act = self.check_activation(value)
        except CommandRejected:
            self.rejected_total += 1
            raise
        return self.f_act

    def set_length(self, value: float) -> float:
        """Hold a new length command (nm); raises CommandRejected (and counts it) if invalid."""
        try:
            self.length_nm = self.check_length(value)
        except CommandRejected:
            self.rejected_total += 1
            raise
        return self.length_nm

    def snapshot(self) -> tuple[float, float]:
        """(f_act, length_nm) held now: the values the next tick's steps all use."""
        return self.f_act, self.length_nm


@dataclass(frozen=True)
class CommandSpec:
    """One command input of the node: topic, driver command name, unit and accepted range.

    Attributes:
        topic: relative topic name (e.g. ``calcium``).
        name: the :class:`~xbridge_ros.core.driver.MuscleDriver` command it sets.
        unit: unit for messages (e.g. ``mol/L``; "" for fractions).
        lo: smallest accepted value (in ``unit``).
        hi: largest accepted value.
        lo_open: True if ``lo`` itself is refused (value must be > lo).
        initial: the value held at start and after reset.
    """

    topic: str
    name: str
    unit: str
    lo: float
    hi: float
    lo_open: bool = False
    initial: float = 0.0


class CommandSet:
    """The latest good value of every command of a mode (held until replaced).

    Args:
        specs: the commands (:class:`CommandSpec`); their ``initial`` values must be
            accepted (else :class:`CommandRejected`).

    A rejected value leaves the held value unchanged and counts in ``rejected_total``.
    """

    def __init__(self, specs: Iterable[CommandSpec]) -> None:
        self._specs = {s.topic: s for s in specs}
        self.rejected_total = 0
        self.values: dict[str, float] = {}
        for s in self._specs.values():
            self.values[s.name] = self.check(s.topic, s.initial)

    @property
    def topics(self) -> tuple[str, ...]:
        """The command topics, in declaration order."""
        return tuple(self._specs)

    def spec(self, topic: str) -> CommandSpec:
        """The spec of a command topic."""
        return self._specs[topic]

    def set_range(self, topic: str, lo: float, hi: float) -> None:
        """Change the accepted range of one command (finite, lo < hi)."""
        lo, hi = float(lo), float(hi)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"{topic} range [{lo!r}, {hi!r}] must be finite with min < max")
        s = self._specs[topic]
        self._specs[topic] = CommandSpec(s.topic, s.name, s.unit, lo, hi, s.lo_open, s.initial)

    def check(self, topic: str, value: float) -> float:
        """The value as a float if the topic accepts it, else raise CommandRejected."""
        s = self._specs[topic]
        v = float(value)
        unit = f" {s.unit}" if s.unit else ""
        if not math.isfinite(v):
            raise CommandRejected(f"{topic} {v!r}{unit} is not finite")
        if v < s.lo or v > s.hi or (s.lo_open and v == s.lo):
            lb = "(" if s.lo_open else "["
            raise CommandRejected(f"{topic} {v!r}{unit} is outside the accepted range "
                                  f"{lb}{s.lo!r}, {s.hi!r}]{unit}")
        return v

    def set(self, topic: str, value: float) -> float:
        """Hold a new value; raises CommandRejected (and counts it) if invalid."""
        try:
            v = self.check(topic, value)
        except CommandRejected:
            self.rejected_total += 1
            raise
        self.values[self._specs[topic].name] = v
        return v

    def reset(self) -> None:
        """Back to the initial values."""
        for s in self._specs.values():
            self.values[s.name] = s.initial

    def snapshot(self) -> dict[str, float]:
        """Driver command name -> value held now (what the next tick's steps all use)."""
        return dict(self.values)


class ThrottledReporter:
    """Emit a repeated message at most once per interval, counting the suppressed ones.

    Args:
        interval_s: minimum time between two emitted messages, s.
        emit: called with the message text (e.g. a logger's ``warning``).
        clock: monotonic time source in s (default :func:`time.monotonic`).
    """

    def __init__(self, interval_s: float, emit: Callable[[str], object],
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.interval_s = float(interval_s)
        self._emit = emit
        self._clock = clock
        self._last: float | None = None
        self.suppressed = 0
        self.total = 0

    def report(self, message: str) -> bool:
        """Count one occurrence; emit it (with the suppressed count) unless throttled."""
        self.total += 1
        now = self._clock()
        if self._last is not None and now - self._last < self.interval_s:
            self.suppressed += 1
            return False
        if self.suppressed:
            message = f"{message} ({self.suppressed} similar message(s) suppressed)"
        self._last = now
        self.suppressed = 0
        self._emit(message)
        return True
