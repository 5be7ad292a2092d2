"""A small stand-in of the ``launch`` / ``launch_ros`` Python API (the launch wheels are
not on PyPI here), for loading the package's launch files in tests.

:func:`load_launch_file` runs a launch file's ``generate_launch_description()`` with
these classes in ``sys.modules`` under the real module names, so the file imports them as
it would the real ones; each class takes the real one's arguments (same names, same
keyword-only ones) and records them. :func:`resolve` evaluates the substitutions used
(launch arguments, path joins, the package share) and :func:`node_parameters` the
parameters a ``Node`` action passes (dicts and YAML parameter files), as ``ros2 launch``
would hand them to the node.
"""

from __future__ import annotations

import os
import sys
import types
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import yaml


class LaunchDescription:
    def __init__(self, initial_entities=None, *, deprecated_reason=None) -> None:
        self.entities = list(initial_entities or [])

    def add_action(self, action) -> None:
        self.entities.append(action)


class DeclareLaunchArgument:
    def __init__(self, name, *, default_value=None, description=None, choices=None,
                 **kwargs) -> None:
        self.name, self.default_value, self.description = name, default_value, description
        self.choices, self.kwargs = choices, kwargs


class EmitEvent:
    def __init__(self, *, event, **kwargs) -> None:
        self.event, self.kwargs = event, kwargs


class RegisterEventHandler:
    def __init__(self, event_handler, **kwargs) -> None:
        self.event_handler, self.kwargs = event_handler, kwargs


class OnProcessExit:
    def __init__(self, *, target_action=None, on_exit, **kwargs) -> None:
        self.target_action, self.on_exit, self.kwargs = target_action, on_exit, kwargs


class Shutdown:
    def __init__(self, *, reason="reason not given") -> None:
        self.reason = reason


class LaunchConfiguration:
    def __init__(self, variable_name, *, default=None) -> None:
        self.variable_name, self.default = variable_name, default


class PathJoinSubstitution:
    def __init__(self, substitutions) -> None:
        self.substitutions = list(substitutions)


class FindPackageShare:
    def __init__(self, package) -> None:
        self.package = package


class ParameterValue:
    def __init__(self, value, *, value_type=None) -> None:
        self.value, self.value_type = value, value_type


class Node:
    """launch_ros.actions.Node (its own arguments; the rest go to ExecuteProcess)."""

    def __init__(self, *, executable, package=None, name=None, namespace=None,
                 exec_name=None, parameters=None, remappings=None, ros_arguments=None,
                 arguments=None, **kwargs) -> None:
        self.executable, self.package, self.name, self.namespace = (executable, package,
                                                                    name, namespace)
        self.parameters, self.remappings = list(parameters or []), remappings
        self.ros_arguments, self.arguments, self.kwargs = ros_arguments, arguments, kwargs


_MODULES = {
    "launch": {"LaunchDescription": LaunchDescription},
    "launch.actions": {"DeclareLaunchArgument": DeclareLaunchArgument, "EmitEvent": EmitEvent,
                       "RegisterEventHandler": RegisterEventHandler},
    "launch.event_handlers": {"OnProcessExit": OnProcessExit},
    "launch.events": {"Shutdown": Shutdown},
    "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration,
                             "PathJoinSubstitution": PathJoinSubstitution},
    "launch_ros": {},
    "launch_ros.actions": {"Node": Node},
    "launch_ros.parameter_descriptions": {"ParameterValue": ParameterValue},
    "launch_ros.substitutions": {"FindPackageShare": FindPackageShare},
}


@contextmanager
def standin_modules():
    """The stand-in modules in ``sys.modules`` (the previous entries restored after)."""
    saved = {name: sys.modules.get(name) for name in _MODULES}
    try:
        for name, attrs in _MODULES.items():
            mod = types.ModuleType(name)
            mod.__dict__.update(attrs)
            sys.modules[name] = mod
        yield
    finally:
        for name, mod in saved.items():
            if mod is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = mod


def load_launch_file(path: Path) -> LaunchDescription:
    """Run ``generate_launch_description()`` of a launch file against the stand-in."""
    with standin_modules():
        code = compile(Path(path).read_text(), str(path), "exec")
        scope: dict[str, Any] = {"__file__": str(path), "__name__": Path(path).stem}
        exec(code, scope)
        desc = scope["generate_launch_description"]()
    assert isinstance(desc, LaunchDescription), f"{path} returns {desc!r}"
    return desc


def arguments(desc: LaunchDescription, given: dict[str, str] | None = None) -> dict[str, Any]:
    """Launch argument name -> value: ``given`` (``name:=value`` on the command line) or the
    declared default."""
    out = {a.name: a.default_value for a in desc.entities
           if isinstance(a, DeclareLaunchArgument)}
    unknown = set(given or {}) - set(out)
    assert not unknown, f"arguments not declared: {sorted(unknown)}"
    out.update(given or {})
    return out


def resolve(value: Any, args: dict[str, Any], share: Path) -> Any:
    """A substitution (or a list of them, concatenated) as text; other values unchanged."""
    if isinstance(value, LaunchConfiguration):
        if value.variable_name not in args:
            assert value.default is not None, f"launch argument {value.variable_name!r} " \
                                              f"is used but not declared"
            return resolve(value.default, args, share)
        return resolve(args[value.variable_name], args, share)
    if isinstance(value, PathJoinSubstitution):
        return os.path.join(*(resolve(s, args, share) for s in value.substitutions))
    if isinstance(value, FindPackageShare):
        assert value.package == "xbridge_ros", value.package
        return str(share)
    if isinstance(value, list) and value and all(
            isinstance(v, (str, LaunchConfiguration, PathJoinSubstitution, FindPackageShare))
            for v in value):
        return "".join(str(resolve(v, args, share)) for v in value)
    return value


def _parameter_value(value: Any, args: dict[str, Any], share: Path) -> Any:
    if isinstance(value, ParameterValue):
        text = resolve(value.value, args, share)
        if value.value_type is str:
            return str(text)
        if value.value_type is float:
            return float(text)
        if value.value_type is bool:
            parsed = yaml.safe_load(str(text))
            assert isinstance(parsed, bool), f"{text!r} is not a bool"
            return parsed
        return yaml.safe_load(str(text)) if isinstance(text, str) else text
    if isinstance(value, (LaunchConfiguration, PathJoinSubstitution)):
        return yaml.safe_load(str(resolve(value, args, share)))  # as launch_ros does
    return value


def node_parameters(node: Node, args: dict[str, Any], share: Path) -> dict[str, Any]:
    """The parameters a Node action gives its node: files (``/**`` or the node's name under
    its namespace) and dicts, later ones overriding earlier ones."""
    out: dict[str, Any] = {}
    name = resolve(node.name, args, share)
    ns = str(resolve(node.namespace, args, share) or "").strip("/")
    for entry in node.parameters:
        if isinstance(entry, dict):
            out.update({k: _parameter_value(v, args, share) for k, v in entry.items()})
            continue
        path = Path(str(resolve(entry, args, share)))
        assert path.is_file(), f"parameter file {path} does not exist"
        data = yaml.safe_load(path.read_text()) or {}
        for key in ("/**", name, f"/{ns}/{name}" if ns else f"/{name}"):
            if key in data:
                out.update(data[key].get("ros__parameters", {}))
    return out
