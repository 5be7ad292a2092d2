"""Stamped commands: applied at their stamp, not at their arrival (no rclpy).

A command that carries a stamp (muscle_node's ``muscle_commands`` JointState) waits in
:class:`TimedCommands` until the model step whose time reaches the stamp: step k of the
schedule ends at ``t0 + k dt`` on the node clock, and it uses the latest sample stamped
at or before that time (``hold``), or the straight line between the samples stamped
before and after it (``linear``; before the first sample the held value, after the last
the last sample). So commands sent ahead of time with the time they are meant for give
the same run whatever their arrival jitter: the ragged force of a length stream arriving
over wall time through the short-range stiffness becomes smooth.

:meth:`TimedCommands.segments` splits a tick's steps into runs of equal commands, which
the loop runs (and records) one after the other.
"""

from __future__ import annotations

import bisect
import threading
from collections.abc import Mapping, Sequence

#: Interpolation modes of stamped commands.
INTERPOLATIONS = ("hold", "linear")


class TimedCommands:
    """Stamped samples of commands, per (muscle index, driver command name).

    Args:
        interpolation: ``hold`` or ``linear`` (see the module docstring).
    """

    def __init__(self, interpolation: str = "hold") -> None:
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation={interpolation!r} must be one of "
                             f"{', '.join(INTERPOLATIONS)}")
        self.linear = interpolation == "linear"
        self._lock = threading.Lock()
        self._q: dict[tuple[int, str], tuple[list[int], list[float]]] = {}

    @property
    def pending(self) -> bool:
        """Whether any sample waits."""
        return bool(self._q)

    def add(self, muscle: int, name: str, t_ns: int, value: float) -> None:
        """A sample of driver command ``name`` of muscle ``muscle`` for clock time ``t_ns``
        (checked by the caller). A sample with the same stamp replaces the earlier one."""
        with self._lock:
            times, values = self._q.setdefault((muscle, name), ([], []))
            k = bisect.bisect_left(times, t_ns)
            if k < len(times) and times[k] == t_ns:
                values[k] = value
            else:
                times.insert(k, t_ns)
                values.insert(k, value)

    def clear(self, muscle: int | None = None) -> None:
        """Forget the samples of one muscle (None: of all), e.g. on reset."""
        with self._lock:
            if muscle is None:
                self._q.clear()
            else:
                for key in [k for k in self._q if k[0] == muscle]:
                    del self._q[key]

    def _value(self, times: list[int], values: list[float], t: int, held: float) -> float:
        k = bisect.bisect_right(times, t)  # samples [0, k) are stamped at or before t
        if k == 0:
            return held
        if not self.linear or k == len(times):
            return values[k - 1]
        t0, t1 = times[k - 1], times[k]
        return values[k - 1] + (values[k] - values[k - 1]) * ((t - t0) / (t1 - t0))

    def segments(self, held: Sequence[Mapping[str, float]], step_end_ns: Sequence[int]
                 ) -> tuple[list[tuple[int, tuple[dict[str, float], ...]]],
                            set[tuple[int, str]]]:
        """The tick's steps as runs of equal commands: ``([(n_steps, commands per muscle)],
        the (muscle, command name) pairs that had samples)``.

        Args:
            held: per muscle, the commands held (the values before any sample applies).
            step_end_ns: the clock time at which each of the tick's steps ends, ns.

        Afterwards the samples used are consumed (for ``linear``, the last one at or before
        the tick's end is kept as the start of the next line); the commands the last step
        used are returned last, for the caller to hold (only the pairs that had samples: a
        plain command that arrived during the tick must not be overwritten).
        """
        with self._lock:
            q = {k: (list(ts), list(vs)) for k, (ts, vs) in self._q.items()}
            end = step_end_ns[-1]
            for key in list(self._q):
                times, values = self._q[key]
                k = bisect.bisect_right(times, end)  # samples used by this tick: [0, k)
                if k == len(times):  # all used: the last step's value is held from now on
                    del self._q[key]
                    continue
                drop = k - 1 if self.linear and k else k  # linear: keep the line's start
                del times[:drop]
                del values[:drop]
        out: list[tuple[int, tuple[dict[str, float], ...]]] = []
        for t in step_end_ns:
            cmds = tuple(dict(h) for h in held)
            for (i, name), (times, values) in q.items():
                cmds[i][name] = self._value(times, values, t, held[i][name])
            if out and out[-1][1] == cmds:
                out[-1] = (out[-1][0] + 1, cmds)
            else:
                out.append((1, cmds))
        return out, set(q)
