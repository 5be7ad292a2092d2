"""The commands a muscle loop holds: validated on arrival, held until replaced (no rclpy).

:class:`CommandSpec` names one command input (topic, driver command, unit, accepted
range, initial value); :class:`CommandSet` holds the latest good value of every command
of a mode; a rejected value raises :class:`CommandRejected` and leaves the held value.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any


class CommandRejected(ValueError):
    """A command value was refused; the message says what was wrong."""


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
        self._watchers: list[tuple[set, Any]] = []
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
        self._changed()
        return v

    def hold(self, name: str, value: float) -> None:
        """Hold an already checked value by driver command name (e.g. the value a stamped
        command reached); KeyError for a name the set does not have."""
        if name not in self.values:
            raise KeyError(f"no command {name!r} (commands: {', '.join(self.values)})")
        self.values[name] = value
        self._changed()

    def reset(self) -> None:
        """Back to the initial values."""
        for s in self._specs.values():
            self.values[s.name] = s.initial
        self._changed()

    def _changed(self) -> None:
        """A held value changed (after it was stored): tell the watchers."""
        for changed, key in self._watchers:
            changed.add(key)

    def watch(self, changed: set, key: Any) -> None:
        """Add ``key`` to the set ``changed`` whenever a held value changes (after the
        value is stored): a reader that pops keys from it and then reads :attr:`values`
        sees every change, without copying unchanged sets (many muscles per tick)."""
        self._watchers.append((changed, key))

    def snapshot(self) -> dict[str, float]:
        """Driver command name -> value held now (what the next tick's steps all use)."""
        return dict(self.values)
