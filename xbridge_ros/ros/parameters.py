"""One way to declare node parameters: a table of :class:`ParameterSpec`, for both executables.

A node's table (e.g. :data:`xbridge_ros.ros.muscle_parameters.MUSCLE_PARAMETERS`) lists
every parameter once: name, default (its type is the parameter's type), description with
units, accepted range, whether it is read-only, and further constraints in words. The
same table gives the declarations (:func:`declare_parameters`), the range checks rclpy
makes on every set, and the docs. rclpy is imported only when declaring, so the tables
import without it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class ParameterSpec:
    """One node parameter.

    Attributes:
        name: parameter name (units in it, e.g. ``dt_s``).
        default: default value; its Python type is the parameter's type (a list: a string
            array, declared typed so that it may be given empty).
        description: what it is, with units.
        range: inclusive ``(lo, hi)`` of a number (integer for int parameters), or None.
        read_only: True if it cannot change after start-up.
        constraints: further constraints in words (shown by ``ros2 param describe``).
    """

    name: str
    default: Any
    description: str
    range: tuple[float, float] | None = None
    read_only: bool = True
    constraints: str = ""


def table(specs: Iterable[ParameterSpec]) -> dict[str, ParameterSpec]:
    """name -> spec, refusing duplicate names (a table is written once)."""
    out: dict[str, ParameterSpec] = {}
    for s in specs:
        if s.name in out:
            raise ValueError(f"parameter {s.name!r} is declared twice")
        out[s.name] = s
    return out


def descriptor(spec: ParameterSpec) -> Any:
    """The rcl_interfaces ParameterDescriptor of a spec (range, read-only, constraints)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    d = ParameterDescriptor(name=spec.name, description=spec.description,
                            read_only=spec.read_only, additional_constraints=spec.constraints)
    if spec.range is not None:
        lo, hi = spec.range
        if isinstance(spec.default, bool) or not isinstance(spec.default, (int, float)):
            raise TypeError(f"parameter {spec.name}: a range needs a number default")
        if isinstance(spec.default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]
    return d


def declare_parameters(node: Any, specs: Iterable[ParameterSpec],
                       error: type[Exception]) -> dict[str, Any]:
    """Declare every parameter of the table on ``node``; name -> value given at start-up.

    Raises:
        error: a value given at start-up has the wrong type or is out of range (one line
            naming the parameter; for a float given as an int, with a hint).
    """
    from rclpy.exceptions import (
        InvalidParameterTypeException,
        InvalidParameterValueException,
        ParameterException,
    )
    from rclpy.parameter import Parameter

    specs = list(specs)
    plain = [s for s in specs if not isinstance(s.default, list)]
    values = {}
    try:  # one call for all (one parameter event instead of one per parameter)
        declared = node.declare_parameters(
            "", [(s.name, s.default, descriptor(s)) for s in plain])
        values.update({s.name: p.value for s, p in zip(plain, declared)})
    except (InvalidParameterTypeException, InvalidParameterValueException,
            ParameterException):
        pass  # find the culprit one by one, for its own message
    for spec in specs:
        if spec.name in values:
            continue
        try:
            if isinstance(spec.default, list):  # a string array, maybe empty
                value = node.declare_parameter(spec.name, Parameter.Type.STRING_ARRAY,
                                               descriptor(spec)).value
                values[spec.name] = list(value) if value is not None else []
                continue
            if node.has_parameter(spec.name):
                values[spec.name] = node.get_parameter(spec.name).value
                continue
            values[spec.name] = node.declare_parameter(spec.name, spec.default,
                                                       descriptor(spec)).value
        except InvalidParameterTypeException as exc:
            hint = f" (write floats with a decimal point, e.g. {spec.default!r})" \
                if isinstance(spec.default, float) else ""
            raise error(f"parameter {spec.name}: {exc}{hint}") from None
        except (InvalidParameterValueException, ParameterException) as exc:
            raise error(f"parameter {spec.name}: {exc}") from None
    return {s.name: values[s.name] for s in specs}


def undeclared_overrides(node: Any, known: Sequence[str] = ()) -> list[str]:
    """Names of parameters given at start-up (``-p name:=value``, a params file) that the
    node did not declare: usually a typo (``dt:=`` for ``dt_s``), silently ignored by rclpy.

    Args:
        node: the rclpy node, after declaring its parameters.
        known: further names to accept (e.g. ``use_sim_time``, declared by rclpy).
    """
    # rclpy keeps the start-up overrides of a node in Node._parameter_overrides and
    # offers no public accessor; this is read-only use of rclpy's own field.
    given = getattr(node, "_parameter_overrides", {}) or {}
    return sorted(n for n in given if not node.has_parameter(n) and n not in known)


# ------------------------------------------------------------------------ docs
#: The lines that enclose a generated parameter table in a Markdown file.
TABLE_BEGIN = ("<!-- parameter table {name}: generated from the ParameterSpec table by "
               "scripts/parameter_docs.py; edit the table in the code, not here -->")
TABLE_END = "<!-- end of parameter table {name} -->"


def _md_value(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        short = f"{value:g}"  # 1e+06, 0.001; a decimal point where it has no exponent
        if float(short) != value:
            return repr(value)
        return short if "e" in short or "." in short or "n" in short else repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(map(str, value)) + "]"
    if isinstance(value, str):
        return f"`{value}`" if value else '""'
    return str(value)


def _md_type(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "double"
    if isinstance(value, list):
        return "string array"
    return "string"


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(specs: Iterable[ParameterSpec], per_muscle: Sequence[str] | None = None,
                   extra_rows: Sequence[Sequence[str]] = ()) -> str:
    """The Markdown table of a parameter table (one row per spec, in table order).

    Args:
        specs: the specs.
        per_muscle: names a muscle of ``muscles`` also takes as ``<muscle>.<name>``
            (a column of its own); None = no such column.
        extra_rows: further rows, cells as text (e.g. rclpy's own ``use_sim_time``).
    """
    head = ["name", "type, default", "range, constraints", "runtime"]
    if per_muscle is not None:
        head.append("per muscle")
    head.append("meaning")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in specs:
        rng = []
        if s.range is not None:
            rng.append(f"[{_md_value(s.range[0])}, {_md_value(s.range[1])}]")
        if s.constraints:
            rng.append(s.constraints)
        row = [f"`{s.name}`", f"{_md_type(s.default)}, {_md_value(s.default)}",
               "; ".join(rng), "read-only" if s.read_only else "yes"]
        if per_muscle is not None:
            row.append("yes" if s.name in per_muscle else "")
        row.append(s.description)
        lines.append("| " + " | ".join(_md_cell(c) for c in row) + " |")
    for extra in extra_rows:
        lines.append("| " + " | ".join(_md_cell(c) for c in extra) + " |")
    return "\n".join(lines)


def replace_table(text: str, name: str, table_md: str) -> str:
    """``text`` with the generated table ``name`` (between :data:`TABLE_BEGIN` and
    :data:`TABLE_END`) replaced by ``table_md``.

    Raises:
        ValueError: the markers of ``name`` are missing or out of order.
    """
    begin, end = TABLE_BEGIN.format(name=name), TABLE_END.format(name=name)
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"no generated parameter table {name!r} (markers {begin!r} ... "
                         f"{end!r})")
    return text[:i] + begin + "\n" + table_md + "\n" + text[j:]
