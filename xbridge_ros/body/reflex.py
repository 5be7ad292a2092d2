"""The hopper's reflex: feed-forward bursts plus delayed, gained spindle Ia feedback (ROS-free).

Activation of loop step k (applied over [t_k, t_k + dt], t_k = k dt)::

    a_k = clip(u_ff(t_k) + gain * max(0, Ia(t_k - D dt) - ia_offset), 0, 1)
    u_ff(t) = burst_activation   if t >= burst_onset_s and
                                    (t - burst_onset_s) mod burst_period_s < burst_duration_s
              baseline_activation otherwise

``Ia(t_j)`` is the Ia rate (spikes/s) the muscle reported at the end of loop step
j - 1 (its state at t_j); ``Ia(t_0)`` and every earlier value are 0 (no afferent signal
before the loop runs). ``D = round(delay_s / dt)`` steps (>= 0): D = 0 uses the latest Ia,
the one reported with the force now being applied. The delay is exact in loop steps, so
the live loop and the offline loop compute the same a_k from the same Ia values.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, replace
from typing import Any

from ..core.params import ParameterError

__all__ = ["Reflex", "ReflexParams"]


@dataclass(frozen=True)
class ReflexParams:
    """Reflex parameters (units in the names).

    Attributes:
        burst_period_s: period of the feed-forward bursts, s (> 0).
        burst_duration_s: duration of each burst, s (0 <= duration <= period).
        burst_onset_s: time of the first burst, s (>= 0).
        burst_activation: activation during a burst, 0..1.
        baseline_activation: activation between bursts, 0..1.
        ia_gain_per_spikes_per_s: activation per spike/s of Ia above the offset (>= 0;
            0 switches the feedback off).
        ia_offset_spikes_per_s: Ia rate below which the feedback is 0, spikes/s (>= 0).
        delay_s: feedback delay, s (>= 0; rounded to whole loop steps).
    """

    burst_period_s: float = 0.35
    burst_duration_s: float = 0.10
    burst_onset_s: float = 0.05
    burst_activation: float = 0.8
    baseline_activation: float = 0.2
    ia_gain_per_spikes_per_s: float = 0.001
    ia_offset_spikes_per_s: float = 50.0
    delay_s: float = 0.02

    def __post_init__(self) -> None:
        for f, v in asdict(self).items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"reflex {f}={v!r} must be a finite number")
            if v < 0:
                raise ParameterError(f"reflex {f}={v!r} must be >= 0")
        if self.burst_period_s <= 0:
            raise ParameterError(f"reflex burst_period_s={self.burst_period_s!r} must be > 0 s")
        if self.burst_duration_s > self.burst_period_s:
            raise ParameterError(f"reflex burst_duration_s={self.burst_duration_s!r} must not "
                                 f"exceed burst_period_s={self.burst_period_s!r}")
        for f in ("burst_activation", "baseline_activation"):
            if getattr(self, f) > 1:
                raise ParameterError(f"reflex {f}={getattr(self, f)!r} must be in [0, 1]")

    def replace(self, **changes: Any) -> ReflexParams:
        """A validated copy with some fields changed."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        """All fields as a dict."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ReflexParams:
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`ParameterError`."""
        unknown = set(data) - set(asdict(cls()))
        if unknown:
            raise ParameterError(f"unknown reflex parameter(s): {', '.join(sorted(unknown))}")
        return cls(**{k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                      for k, v in data.items()})


class Reflex:
    """Computes a_k from the loop time and the Ia history (see the module docstring).

    Args:
        params: the reflex parameters.
        loop_dt_s: the loop step, s.
    """

    def __init__(self, params: ReflexParams, loop_dt_s: float) -> None:
        if not (math.isfinite(loop_dt_s) and loop_dt_s > 0):
            raise ParameterError(f"loop_dt_s={loop_dt_s!r} must be > 0 s")
        self.params = params
        self.loop_dt_s = float(loop_dt_s)
        self.delay_steps = int(round(params.delay_s / self.loop_dt_s))
        self.reset()

    def reset(self) -> None:
        """Back to t = 0 with Ia(t_0) = 0 and no history."""
        self._ia: deque[float] = deque([0.0] * (self.delay_steps + 1),
                                       maxlen=self.delay_steps + 1)

    def feed_forward(self, t_s: float) -> float:
        """u_ff(t): the feed-forward activation at time t (s)."""
        p = self.params
        if t_s + 1e-12 < p.burst_onset_s:
            return p.baseline_activation
        phase = math.fmod(t_s - p.burst_onset_s + 1e-12, p.burst_period_s)
        return p.burst_activation if phase < p.burst_duration_s else p.baseline_activation

    @property
    def delayed_ia_spikes_per_s(self) -> float:
        """Ia(t_k - D dt): the Ia value the next activation uses, spikes/s."""
        return self._ia[0]

    def activation(self, t_s: float) -> float:
        """a_k at loop time t_k (s), from the delayed Ia now in the history."""
        p = self.params
        fb = p.ia_gain_per_spikes_per_s * max(0.0, self._ia[0] - p.ia_offset_spikes_per_s)
        return min(1.0, max(0.0, self.feed_forward(t_s) + fb))

    def push_ia(self, ia_spikes_per_s: float) -> None:
        """Record the Ia the muscle reported at the end of a loop step."""
        v = float(ia_spikes_per_s)
        if not math.isfinite(v):
            raise ParameterError(f"Ia rate {ia_spikes_per_s!r} spikes/s is not finite")
        self._ia.append(v)
