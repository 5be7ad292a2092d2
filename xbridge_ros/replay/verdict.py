"""What a replay's deviations mean: bit-identity on the recording's platform, a tolerance
elsewhere (no ROS).

A recording stores the fingerprint of the platform that made it
(:mod:`xbridge_ros.core.platform_id`). :func:`platform_match` compares it with this
machine for the backend of the replay:

* ``same``: the processor features, the libraries and the backend that decide the last
  bits are those of the recording, so the replay must be bit-identical (any differing
  tick fails).
* ``other``: recorded on another platform (or replayed with another backend), and
  ``unknown``: recorded without a fingerprint (recordings made before the field existed,
  e.g. those in tests/data). The last bits are then the processor's choice, not the
  code's: every continuous output must stay within ``rtol`` (default :data:`DEFAULT_RTOL`)
  of that output's range over the compared ticks. The slack flag is a threshold decision
  on a force of rounding size; where it flips without moving any continuous output beyond
  the tolerance, the flips are counted and reported, not failed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..core.platform_id import (
    PLATFORM_KEY,
    describe_difference,
    parse_fingerprint,
    platform_fingerprint,
)

#: Default tolerance across platforms: relative to each output's range over the run.
DEFAULT_RTOL = 1e-9


@dataclass(frozen=True)
class PlatformMatch:
    """How the platform of a recording compares with this one."""

    status: str
    """``same``, ``other`` or ``unknown``."""
    detail: str
    """What differs (``other``), or why nothing is known (``unknown``); "" for ``same``."""
    recorded: dict[str, Any] | None
    current: dict[str, Any]


def platform_match(metadata: dict[str, str], recorded_backend: str,
                   replay_backend: str) -> PlatformMatch:
    """Compare the recording's stored fingerprint with this machine's for the replay."""
    current = platform_fingerprint(replay_backend)
    recorded = parse_fingerprint(metadata.get(PLATFORM_KEY))
    if recorded is None:
        return PlatformMatch("unknown", "recorded without a platform fingerprint", None,
                             current)
    if recorded == current:
        return PlatformMatch("same", "", recorded, current)
    detail = describe_difference(recorded, current)
    if recorded_backend != replay_backend and "backend" not in detail:
        detail = f"backend {recorded_backend} (here {replay_backend}); " + detail
    return PlatformMatch("other", detail, recorded, current)


@dataclass(frozen=True)
class Verdict:
    """The outcome of a verification, with its one-line summary."""

    ok: bool
    exact: bool
    """Whether bit-identity was required (same platform, or asked for)."""
    line: str
    """One line: platform, what was required, the result and the largest deviation."""
    worst_output: str = ""
    worst_relative: float = 0.0
    """Largest deviation of a continuous output relative to its range."""
    slack_flips: int = 0


def relative_deviation(max_abs: float, scale: float) -> float:
    """``max_abs`` over an output's range ``scale`` (inf where a constant output moved)."""
    if math.isnan(max_abs):
        return math.inf
    if max_abs == 0.0:
        return 0.0
    return max_abs / scale if scale > 0.0 else math.inf


def judge(devs: Sequence[Any], match: PlatformMatch, *, rtol: float = DEFAULT_RTOL,
          exact: bool | None = None) -> Verdict:
    """The verdict on ``devs`` (:class:`xbridge_ros.replay.Deviation` s): bit-identity
    where ``exact`` (default: on the recording's own platform), else within ``rtol`` of
    each continuous output's range."""
    if exact is None:
        exact = match.status == "same"
    where = {"same": "recorded on this platform",
             "other": f"recorded on another platform ({match.detail})",
             "unknown": "platform unknown, recorded without a fingerprint"}[match.status]
    continuous = [d for d in devs if not math.isnan(d.scale)]
    flags = [d for d in devs if math.isnan(d.scale)]
    worst, worst_rel = "", 0.0
    for d in continuous:
        rel = relative_deviation(d.max_abs, d.scale)
        if rel > worst_rel or not worst:
            worst, worst_rel = d.output, rel
    flips = sum(d.mismatches for d in flags)
    differing = sum(d.mismatches for d in devs)
    if exact:
        ok = differing == 0
        if ok:
            line = f"bit-identical ({where})"
        else:
            line = (f"{where}, so bit-identity is required: {differing} output values "
                    f"differ (largest {worst_rel:.3g} of its range, {worst})")
        return Verdict(ok, True, line, worst, worst_rel, flips)
    ok = worst_rel <= rtol
    flip_note = f"; {flips} slack-flag flips at the force threshold" if flips else ""
    if differing == 0:
        line = f"bit-identical ({where})"
    elif ok:
        line = (f"{where}: within {rtol:.3g} of each output's range (largest {worst_rel:.3g}, "
                f"{worst}){flip_note}")
    else:
        line = (f"{where}: beyond {rtol:.3g} of the output's range: {worst} deviates by "
                f"{worst_rel:.3g} of its range{flip_note}")
    return Verdict(ok, False, line, worst, worst_rel, flips)
