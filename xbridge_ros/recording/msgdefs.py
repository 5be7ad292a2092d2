"""Message types of the recordings and their ``ros2msg`` schema texts (``msg_defs/``)."""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path

from .. import resources
from .errors import RecordingError

FLOAT64 = "std_msgs/msg/Float64"
BOOL = "std_msgs/msg/Bool"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
JOINT_STATE = "sensor_msgs/msg/JointState"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
#: Types written as CDR bytes the caller serialised (muscle_node's muscle_states and
#: muscle_activity, its /diagnostics): the writer checks only the encapsulation header.
RAW_TYPES = (JOINT_STATE, DIAGNOSTIC_ARRAY)
SUPPORTED_TYPES = (FLOAT64, BOOL, FLOAT64_MULTI_ARRAY, *RAW_TYPES)

#: ROS 2 type description hashes (RIHS01), as rosbag2 stores them in ``topic_type_hash``.
TYPE_HASHES = {
    FLOAT64: "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a",
    BOOL: "RIHS01_feb91e995ff9ebd09c0cb3d2aed18b11077585839fb5db80193b62d74528f6c9",
    FLOAT64_MULTI_ARRAY: (
        "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f"
    ),
    JOINT_STATE: "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    DIAGNOSTIC_ARRAY: (
        "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e"
    ),
}

_SEPARATOR = "=" * 80
_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 "
    "string wstring".split()
)





def msg_defs_dir() -> Path:
    """Return the directory holding the ``.msg`` schema texts (``msg_defs/<pkg>/msg/<T>.msg``).

    Looked up like every installed file of the package (see
    :func:`xbridge_ros.resources.msg_defs_dir`): the ament index, then
    ``sys.prefix/share/xbridge_ros``, then the source tree.
    """
    try:
        return resources.msg_defs_dir()
    except FileNotFoundError as exc:
        raise RecordingError(str(exc)) from None


def _split_type(msg_type: str) -> tuple[str, str]:
    """Split ``pkg/msg/Name`` or ``pkg/Name`` into ``(pkg, Name)``."""
    parts = msg_type.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise RecordingError(f"message type {msg_type!r} is not of the form pkg/msg/Name")


def normalize_type(msg_type: str) -> str:
    """Return the ``pkg/msg/Name`` spelling of a message type name."""
    pkg, name = _split_type(msg_type)
    return f"{pkg}/msg/{name}"


def _msg_dependencies(text: str, package: str) -> list[str]:
    """Return the sorted non-primitive field types (``pkg/Name``) used by a ``.msg`` text."""
    deps = set()
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        ftype = line.split()[0]
        ftype = re.sub(r"\[[^\]]*\]$", "", ftype)  # arrays / sequences
        ftype = re.sub(r"<=\d+$", "", ftype)  # bounded strings
        if ftype in _PRIMITIVES:
            continue
        if "/" in ftype:
            pkg, name = _split_type(ftype)
            deps.add(f"{pkg}/{name}")
        else:
            deps.add(f"{package}/{ftype}")
    return sorted(deps)


@cache
def _read_msg_file(package: str, name: str) -> str:
    """Return the text of ``msg_defs/<package>/msg/<name>.msg``."""
    path = msg_defs_dir() / package / "msg" / f"{name}.msg"
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RecordingError(f"no message definition for {package}/msg/{name}: {exc}") from None


@cache
def schema_text(msg_type: str) -> str:
    """Return the full ``ros2msg`` schema text for ``msg_type`` (``pkg/msg/Name``).

    Dependencies follow depth-first, each after a line of 80 ``=`` and a ``MSG: pkg/Name`` line,
    the concatenation rosbag2's MCAP plugin writes and Foxglove / mcap_ros2 parse.
    """
    seen: set[str] = set()

    def full(package: str, name: str) -> str:
        text = _read_msg_file(package, name)
        out = text
        for dep in _msg_dependencies(text, package):
            if dep in seen:
                continue
            seen.add(dep)
            dep_pkg, dep_name = dep.split("/")
            if not out.endswith("\n"):
                out += "\n"
            out += f"{_SEPARATOR}\nMSG: {dep}\n" + full(dep_pkg, dep_name)
        return out

    return full(*_split_type(msg_type))
