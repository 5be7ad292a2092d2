"""Where the package's installed files are: config, protocols, body models, message defs.

Looked up, in order, in the ament index (a colcon install or a sourced ROS
workspace), in ``sys.prefix/share/xbridge_ros`` (a plain pip install), and in the
source checkout (an editable install), so the same code finds them everywhere.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .errors import UserError

PACKAGE = "xbridge_ros"


def _candidates() -> list[Path]:
    found: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory
        found.append(Path(get_package_share_directory(PACKAGE)))
    except Exception:  # not importable, AMENT_PREFIX_PATH unset, or not registered
        pass
    found.append(Path(sys.prefix) / "share" / PACKAGE)
    found.append(Path(__file__).resolve().parents[1])
    return found


def _locate(subdir: str) -> Path:
    candidates = _candidates()
    for c in candidates:
        if (c / subdir).is_dir():
            return c / subdir
    raise FileNotFoundError(
        f"cannot find {PACKAGE}'s {subdir} directory (tried {', '.join(map(str, candidates))})")


def share_dir() -> Path:
    """The package's share directory (the one holding ``config/``)."""
    return _locate("config").parent


def config_dir() -> Path:
    """The installed ``config`` directory."""
    return _locate("config")


def protocols_dir() -> Path:
    """The directory of named protocols (``config/protocols``)."""
    return config_dir() / "protocols"


def msg_defs_dir() -> Path:
    """The directory of the ros2msg schema texts (``msg_defs``)."""
    return _locate("msg_defs")


def models_dir() -> Path:
    """The directory of the shipped body models (``config/models``: MJCF, muscle files)."""
    return _locate("config/models")


def executable(name: str) -> str:
    """Path of one of the package's executables (``muscle_node``, ``body_node``, ...): next
    to this Python, on PATH, or where ``ros2 run`` looks (``<package prefix>/lib/
    xbridge_ros/NAME``). Raises FileNotFoundError with a one-line hint."""
    import shutil

    here = Path(sys.executable).parent / name
    if here.is_file():
        return str(here)
    found = shutil.which(name)
    if found:
        return found
    try:
        from ament_index_python.packages import get_package_prefix

        exe = Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE / name
        if exe.is_file():
            return str(exe)
    except Exception:  # ament index not importable or package not registered
        pass
    raise FileNotFoundError(f"cannot find the executable {name!r} (run scripts/setup.sh, or "
                            "source your ROS workspace)")


def find_executable(name: str) -> str:
    """:func:`executable`, but a missing executable is a :class:`~xbridge_ros.errors.UserError`
    (one line for the user)."""
    try:
        return executable(name)
    except FileNotFoundError as exc:
        raise UserError(str(exc)) from None
