"""QoS profiles as rosbag2 records them (``offered_qos_profiles``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .rosbag2_yaml import dump_yaml

_INFINITE_NS = 9223372036854775807  # RMW_DURATION_INFINITE as rosbag2 records it

def _duration(ns: int | None) -> dict[str, int]:
    """rosbag2 ``{sec, nsec}`` form of a duration in ns (``None`` = infinite)."""
    ns = _INFINITE_NS if ns is None else int(ns)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_profile(
    *,
    history: str = "keep_last",
    depth: int = 10,
    reliability: str = "reliable",
    durability: str = "volatile",
    deadline_ns: int | None = None,
    lifespan_ns: int | None = None,
    liveliness: str = "automatic",
    liveliness_lease_duration_ns: int | None = None,
    avoid_ros_namespace_conventions: bool = False,
) -> dict[str, Any]:
    """Return one QoS profile in the rosbag2 (metadata version 9) form.

    Policy names are rmw's lower-case strings (``keep_last``, ``best_effort``,
    ``transient_local``...). Durations are in ns; ``None`` means infinite, recorded as
    ``sec: 9223372036, nsec: 854775807`` like rosbag2 records a default publisher's offer.
    """
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": _duration(deadline_ns),
        "lifespan": _duration(lifespan_ns),
        "liveliness": liveliness,
        "liveliness_lease_duration": _duration(liveliness_lease_duration_ns),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


#: The default offered QoS: reliable, volatile, keep-last depth 10.
DEFAULT_QOS_PROFILE = qos_profile()


def qos_profile_from_rclpy(profile: Any) -> dict[str, Any]:
    """Convert an ``rclpy.qos.QoSProfile`` (duck-typed; rclpy is not imported) to rosbag2 form.

    Durations are taken as given (``Duration(nanoseconds=0)`` is rmw's "default", kept as 0).
    """

    def name(policy: Any) -> str:
        return str(getattr(policy, "name", policy)).lower()

    def ns(duration: Any) -> int:
        return int(getattr(duration, "nanoseconds", duration))

    return qos_profile(
        history=name(profile.history),
        depth=profile.depth,
        reliability=name(profile.reliability),
        durability=name(profile.durability),
        deadline_ns=ns(profile.deadline),
        lifespan_ns=ns(profile.lifespan),
        liveliness=name(profile.liveliness),
        liveliness_lease_duration_ns=ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


def qos_list(qos: Any) -> list[dict[str, Any]]:
    """Normalize ``None`` / a profile dict / an rclpy profile / a sequence of them to a list."""
    if qos is None:
        return [dict(DEFAULT_QOS_PROFILE)]
    if isinstance(qos, Mapping):
        return [dict(qos)]
    if hasattr(qos, "reliability"):
        return [qos_profile_from_rclpy(qos)]
    if isinstance(qos, (list, tuple)):
        return [p for item in qos for p in qos_list(item)]
    raise TypeError(f"unsupported QoS specification {qos!r}")



def qos_profiles_yaml(qos: Any = None) -> str:
    """Return the ``offered_qos_profiles`` channel-metadata text (a YAML list, rosbag2 form).

    ``qos`` is ``None`` (default profile), a profile dict from :func:`qos_profile`, an rclpy
    ``QoSProfile``, or a sequence of those.
    """
    return dump_yaml(qos_list(qos))
