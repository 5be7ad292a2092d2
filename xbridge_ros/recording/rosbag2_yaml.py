"""The small block-style YAML writer of rosbag2 texts (``metadata.yaml``,
``offered_qos_profiles``), in the form rosbag2 (yaml-cpp) writes them."""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from typing import Any

_PLAIN = re.compile(r"[A-Za-z_/][A-Za-z0-9_./-]*")
_YAML_WORDS = frozenset("true false yes no on off null y n ~".split())


def _yaml_scalar(value: Any) -> str:
    if value is True:
        return "true"
    if value is False:
        return "false"
    if value is None:
        return "~"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    text = str(value)
    if _PLAIN.fullmatch(text) and text.lower() not in _YAML_WORDS:
        return text
    return json.dumps(text)  # a JSON string is a valid YAML double-quoted scalar


def _yaml_lines(obj: Any, indent: int) -> list[str]:
    """Block-style YAML lines (yaml-cpp-like indentation) for dicts, lists and scalars."""
    pad = " " * indent
    lines: list[str] = []
    if isinstance(obj, Mapping):
        for key, value in obj.items():
            if isinstance(value, (Mapping, list)) and value:
                lines.append(f"{pad}{key}:")
                lines.extend(_yaml_lines(value, indent + 2))
            elif isinstance(value, Mapping):
                lines.append(f"{pad}{key}: {{}}")
            elif isinstance(value, list):
                lines.append(f"{pad}{key}: []")
            else:
                lines.append(f"{pad}{key}: {_yaml_scalar(value)}")
    elif isinstance(obj, list):
        for item in obj:
            if isinstance(item, Mapping) and item:
                sub = _yaml_lines(item, indent + 2)
                lines.append(f"{pad}- {sub[0].lstrip()}")
                lines.extend(sub[1:])
            elif isinstance(item, (Mapping, list)):
                if item:
                    raise TypeError("nested lists are not supported")
                lines.append(f"{pad}- {'{}' if isinstance(item, Mapping) else '[]'}")
            else:
                lines.append(f"{pad}- {_yaml_scalar(item)}")
    else:
        lines.append(pad + _yaml_scalar(obj))
    return lines


def dump_yaml(obj: Any) -> str:
    return "\n".join(_yaml_lines(obj, 0))


#: Version of the rosbag2 bag metadata (``metadata.yaml``) written.
ROSBAG2_METADATA_VERSION = 9


def bag_metadata(topics: list[dict[str, Any]], files: list[dict[str, Any]]) -> dict[str, Any]:
    """rosbag2 BagMetadata (version 9); times in ns.

    Args:
        topics: per topic ``name``, ``type``, ``qos`` (list of profile dicts), ``hash``
            (type description hash, may be ""), ``count``, ``first_ns``, ``last_ns``
            (-1 without messages).
        files: per storage file ``path`` (relative), ``count``, ``first_ns``, ``last_ns``.
    """

    def span(items: list[dict[str, Any]]) -> tuple[int, int]:
        used = [i for i in items if i["count"]]
        if not used:
            return 0, 0
        start = min(i["first_ns"] for i in used)
        return start, max(i["last_ns"] for i in used) - start

    start, duration = span(topics)
    return {
        "version": ROSBAG2_METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(t["count"] for t in topics),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t["name"],
                    "type": t["type"],
                    "serialization_format": "cdr",
                    "offered_qos_profiles": t["qos"],
                    "type_description_hash": t["hash"],
                },
                "message_count": t["count"],
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f["path"] for f in files],
        "files": [
            {
                "path": f["path"],
                "starting_time": {"nanoseconds_since_epoch": span([f])[0]},
                "duration": {"nanoseconds": span([f])[1]},
                "message_count": f["count"],
            }
            for f in files
        ],
        "custom_data": {},
        "ros_distro": ros_distro(),
    }


#: rclpy's major version -> the ROS 2 distribution it was released for.
RCLPY_DISTROS = {3: "humble", 7: "jazzy", 9: "kilted"}


def ros_distro() -> str:
    """The ROS 2 distribution of this environment: ``ROS_DISTRO`` (set by a ROS
    installation's setup script), else that of the installed rclpy wheel (the PyPI wheels
    set no environment; ``ros_rclpy`` 9.x is Kilted), else ``""`` (no ROS: a recording
    written by a ROS-free script). rclpy is not imported."""
    import os

    env = os.environ.get("ROS_DISTRO", "")
    if env:
        return env
    from importlib import metadata
    for dist in ("ros_rclpy", "rclpy"):
        try:
            version = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
        try:
            return RCLPY_DISTROS.get(int(version.split(".")[0]), "")
        except ValueError:
            return ""
    return ""
