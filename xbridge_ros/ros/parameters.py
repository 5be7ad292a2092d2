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

    values = {}
    for spec in specs:
        try:
            if isinstance(spec.default, list):  # a string array, maybe empty
                value = node.declare_parameter(spec.name, Parameter.Type.STRING_ARRAY,
                                               descriptor(spec)).value
                values[spec.name] = list(value) if value is not None else []
                continue
            values[spec.name] = node.declare_parameter(spec.name, spec.default,
                                                       descriptor(spec)).value
        except InvalidParameterTypeException as exc:
            hint = f" (write floats with a decimal point, e.g. {spec.default!r})" \
                if isinstance(spec.default, float) else ""
            raise error(f"parameter {spec.name}: {exc}{hint}") from None
        except (InvalidParameterValueException, ParameterException) as exc:
            raise error(f"parameter {spec.name}: {exc}") from None
    return values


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
