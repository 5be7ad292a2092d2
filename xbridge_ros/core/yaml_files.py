"""Reading a YAML file whose top level is a mapping, with one-line errors (ROS-free).

Every YAML input of the package (parameter files, protocols, fit specs, the hopper muscle
file, spindle parameter files) is read by :func:`load_yaml_mapping`, so each bad input
gets the same clear, single-line message, raised as the caller's own error class (which
the command-line tools and nodes turn into one line on stderr and exit status 2).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

__all__ = ["load_yaml_mapping"]

_KINDS = {list: "a list", str: "a string", int: "a number", float: "a number",
          bool: "a boolean"}


def load_yaml_mapping(path: str | os.PathLike[str], what: str,
                      error_cls: type[Exception]) -> dict[Any, Any]:
    """The top-level mapping of the YAML file ``path``.

    Args:
        path: the file.
        what: what the file is, for the messages (``"parameter file"``, ``"fit spec"``).
        error_cls: the exception class raised (called with one message string).

    Returns:
        The mapping (a dict) at the top level of the file.

    Raises:
        error_cls: with a one-line message naming the file if it does not exist, is a
            directory, cannot be read, is not UTF-8 text, is not valid YAML, is empty or
            does not hold a mapping at its top level.
    """
    import yaml

    where = f"{what} {os.fspath(path)}"
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise error_cls(f"{where} does not exist") from None
    except IsADirectoryError:
        raise error_cls(f"{where} is a directory, not a file") from None
    except OSError as exc:
        if Path(path).is_dir():  # e.g. PermissionError for a directory on Windows
            raise error_cls(f"{where} is a directory, not a file") from None
        raise error_cls(f"cannot read {where}: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")  # a leading byte-order mark is skipped by the parser
    except UnicodeDecodeError as exc:
        raise error_cls(f"{where} is not UTF-8 text (byte {exc.start} is "
                        f"0x{raw[exc.start]:02x})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise error_cls(f"{where} is not valid YAML: {_yaml_problem(exc, text)}") from None
    except RecursionError:
        raise error_cls(f"{where} is not usable YAML: it is nested too deeply") from None
    if data is None:
        raise error_cls(f"{where} is empty: it must hold a mapping of keys to values")
    if not isinstance(data, dict):
        kind = _KINDS.get(type(data), type(data).__name__)
        raise error_cls(f"{where} must hold a mapping of keys to values at the top level, "
                        f"not {kind}")
    return data


def _first_line(text: object) -> str:
    lines = ("" if text is None else str(text)).strip().splitlines()
    return lines[0].strip() if lines else ""


def _yaml_problem(exc: Exception, text: str) -> str:
    """One line for a PyYAML error: line (1-based), column and the first line of the
    problem, with its context (``while parsing a flow sequence at line 3``) if any."""
    import yaml

    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem_mark is not None:
        mark = exc.problem_mark
        msg = f"line {mark.line + 1}, column {mark.column + 1}: "
        problem, context = _first_line(exc.problem) or "syntax error", _first_line(exc.context)
        if context and problem.startswith("but "):  # "expected a single document ...,
            return msg + f"{context}, {problem}"    # but found another document"
        msg += problem
        if context:
            msg += f" ({context}"
            if exc.context_mark is not None:
                msg += f" at line {exc.context_mark.line + 1}"
            msg += ")"
        return msg
    if isinstance(exc, yaml.reader.ReaderError):  # e.g. a NUL or control character
        line = text.count("\n", 0, max(exc.position, 0)) + 1
        return f"line {line}: unacceptable character #x{exc.character:04x}: {exc.reason}"
    return _first_line(exc) or "syntax error"
