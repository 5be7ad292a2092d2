"""Experiment protocols as data: a small YAML language, its loader and its expander.

A protocol file (``config/protocols/NAME.yaml``) describes one experiment: the
time step, optional parameter overrides, a list of segments (what activation
and length command to apply, for how long), an optional sweep of variables
(every combination becomes one *variant*, one cell of a batch), what to read
out, and a reduced ("quick") form for tests. ROS-free: ``protocol_player``
plays one variant of :func:`expand` as timed messages, the ``xbridge
experiment`` runner plays all of them at once as one batch.

Units: time s, lengths nm, velocities nm s^-1, activation a fraction 0..1.

The language
------------
Top-level keys (``*`` = required)::

    name: force_velocity          # defaults to the file name
    title: "..."                  # one line for figures and listings
    description: "..."            # free text
    analysis: force_velocity      # which analysis of xbridge_ros.experiments.thesis (optional)
    dt_s: 0.001                 * # time step, s (a number or expression)
    params:                       # parameter overrides: a preset, then fields
      preset: thesis              #   (field values may be expressions of sweep variables)
      passive_offset_N_per_m2: 60000
    vars:                         # named constants, evaluated in order; may use
      L0: 1160                    #   earlier vars and the sweep variables
      ramp_s: 0.05
    sweep:                        # variables -> values; several variables give their
      f_act: [1.0, 0.5]           #   product (the first varies slowest); a value list
      v_L0_per_s:                 #   holds numbers and/or {linspace: [start, stop, num]}
        - {linspace: [-8, 8, 33]} #   items, concatenated; exact duplicates are dropped
    initial_length_nm: "L0"     * # the length at rest before the first step, nm
    segments:                   * # played in order
      - name: settle              # optional, unique; used by t0 and readouts
        duration_s: 2             # * rounded to whole steps (0 allowed: skipped)
        f_act: f_act              # activation; default: where the previous segment ended
        f_act_end: 1.0            # optional: ramp activation linearly to this value
        hold: true                # one length mode (default hold): see below
        settle: true              # optional: a settling hold that expand(scale=) may shorten
      - {name: ramp, duration_s: ramp_s, f_act: f_act, velocity_nm_per_s: "-v_L0_per_s*L0"}
    t0: {segment: ramp, at: 0.5}  # t = 0 at this point (the thesis's convention);
                                  #   ``t0_segment: ramp`` is short for at: 0 (its start)
    readout:                      # what the experiment measures, as data
      - {name: force_mid, quantity: force, segment: ramp, at: 0.5, reduce: value,
         description: "total force at the ramp midpoint (1392 nm)"}
    quick:                        # the reduced form (tests): overrides of vars/sweep
      vars: {settle_s: 0.5}
      sweep: {v_L0_per_s: [-8, 0, 8]}

Length modes of a segment (at most one; none means ``hold``):

* ``hold: true`` -- keep the command where the previous segment left it.
* ``length_nm: X`` -- step the command to X at the segment's first step, then hold.
* ``ramp_to_nm: X`` -- ramp linearly from the current command to exactly X.
* ``velocity_nm_per_s: v`` -- move at dL/dt = v (positive lengthens, negative
  shortens: the *opposite* of the thesis's force-velocity sign, where positive
  is shortening), i.e. by v * dt per step.

Values written as numbers are used as they are; strings are arithmetic
expressions over the vars and sweep variables: numbers, names, ``+ - * / **
%``, parentheses, unary minus and the functions ``min max abs sqrt exp log``.
They are parsed with :mod:`ast` and walked by a whitelist evaluator; nothing is
ever passed to ``eval``.

Sampling
--------
Row k of the expanded arrays is the input of step k, which runs from k dt to
(k + 1) dt; ``t[k] = (k + 1) dt - t0`` is the time at which the step has
brought the command to ``cmd_length[k]`` (the convention of
:func:`xbridge_ros.core.simulate.simulate`, whose output row k is the state
after step k). A segment of n steps has its command at step j = 1..n at the
fraction j / n of the way through it. Readout point ``at`` = a in [0, 1] of a
segment starting at step s is row s - 1 + round(a n): ``at: 0`` is the state
just before the segment, ``at: 1`` the state at its end. Variants shorter than
the longest are padded by repeating their last row (an isometric hold at the
final activation); ``Expansion.n_steps`` gives each variant's own length.
"""

from __future__ import annotations

import ast
import itertools
import math
import operator
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .params import HalfSarcomereParams, ParameterError
from .protocol_io import ProtocolError
from .simulate import OUTPUT_COLUMNS

__all__ = [
    "LENGTH_MODES", "READOUT_REDUCTIONS", "Expansion", "ProtocolSpec", "ProtocolSpecError",
    "Readout", "SegmentSpan", "describe", "evaluate_expression", "expand",
    "list_protocols", "load_protocol", "protocol_path", "spec_from_dict",
]

#: Keys that choose how a segment moves the length command.
LENGTH_MODES = ("hold", "length_nm", "ramp_to_nm", "velocity_nm_per_s")
#: How a readout reduces a quantity over its segment.
READOUT_REDUCTIONS = ("value", "max", "min", "mean")
_TOP_KEYS = {"name", "title", "description", "analysis", "dt_s", "params", "vars", "sweep",
             "initial_length_nm", "segments", "t0", "t0_segment", "readout", "quick", "notes"}
_SEGMENT_KEYS = {"name", "duration_s", "f_act", "f_act_end", "settle", "label", *LENGTH_MODES}
_READOUT_KEYS = {"name", "quantity", "segment", "at", "reduce", "description"}
_MAX_EXPRESSION_CHARS = 200


class ProtocolSpecError(ProtocolError):
    """A protocol file or spec is unusable; the message names the file and the key."""


# ------------------------------------------------------------------ expressions
_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow, ast.Mod: operator.mod}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_FUNCTIONS = {"min": min, "max": max, "abs": abs, "sqrt": math.sqrt, "exp": math.exp,
              "log": math.log}


def evaluate_expression(value: Any, names: Mapping[str, float], where: str = "value") -> float:
    """The number a protocol value stands for.

    Args:
        value: an int or float (returned as float), or a string holding an
            arithmetic expression (see the module docstring).
        names: the variables the expression may use.
        where: what the value is, for error messages (e.g. ``"segments[2].duration_s"``).

    Raises:
        ProtocolSpecError: a bool or other type, a syntax error, an unknown
            name or function, a disallowed construct, or a non-finite result.
    """
    if isinstance(value, bool):
        raise ProtocolSpecError(f"{where}: {value!r} is a boolean, expected a number")
    if isinstance(value, (int, float)):
        result = float(value)
    elif isinstance(value, str):
        text = value.strip()
        if len(text) > _MAX_EXPRESSION_CHARS:
            raise ProtocolSpecError(
                f"{where}: expression longer than {_MAX_EXPRESSION_CHARS} characters")
        try:
            tree = ast.parse(text, mode="eval")
        except SyntaxError:
            raise ProtocolSpecError(f"{where}: {value!r} is not a valid expression") from None
        try:
            result = float(_walk(tree.body, names, where, value))
        except (ZeroDivisionError, OverflowError, ValueError, TypeError) as exc:
            if isinstance(exc, ProtocolSpecError):
                raise
            raise ProtocolSpecError(f"{where}: {value!r} cannot be evaluated: {exc}") from None
    else:
        raise ProtocolSpecError(
            f"{where}: {value!r} is a {type(value).__name__}, expected a number or an "
            f"expression string")
    if not math.isfinite(result):
        raise ProtocolSpecError(f"{where}: {value!r} evaluates to {result!r}, not finite")
    return result


def _walk(node: ast.AST, names: Mapping[str, float], where: str, text: str) -> float:
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise ProtocolSpecError(f"{where}: {text!r}: only numbers may appear as constants")
        return float(node.value)
    if isinstance(node, ast.Name):
        if node.id not in names:
            known = ", ".join(sorted(names)) or "none"
            raise ProtocolSpecError(
                f"{where}: {text!r}: unknown name {node.id!r} (known: {known})")
        return float(names[node.id])
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        a = _walk(node.left, names, where, text)
        b = _walk(node.right, names, where, text)
        if isinstance(node.op, ast.Pow) and (abs(b) > 100 or abs(a) > 1e100):
            raise ProtocolSpecError(f"{where}: {text!r}: power too large")
        return _BINOPS[type(node.op)](a, b)
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        return _UNARY[type(node.op)](_walk(node.operand, names, where, text))
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
            and node.func.id in _FUNCTIONS and not node.keywords:
        args = [_walk(a, names, where, text) for a in node.args]
        return float(_FUNCTIONS[node.func.id](*args))
    raise ProtocolSpecError(
        f"{where}: {text!r}: {type(node).__name__} is not allowed (numbers, names, "
        f"+ - * / ** %, and {', '.join(_FUNCTIONS)} only)")


# ------------------------------------------------------------------------ spec
@dataclass(frozen=True)
class Readout:
    """One measured quantity of an experiment.

    Attributes:
        name: key of the value in results.
        quantity: a :data:`xbridge_ros.core.simulate.OUTPUT_COLUMNS` series (``force``,
            ``force_active``, ``f_bound``, ...), in that series' unit.
        segment: the segment it is read over.
        at: for ``reduce: value``, the point in the segment, 0 (just before) .. 1 (end).
        reduce: ``value``, ``max``, ``min`` or ``mean`` over the segment's steps.
        description: what it means, for people.
    """

    name: str
    quantity: str
    segment: str
    at: float = 1.0
    reduce: str = "value"
    description: str = ""


@dataclass(frozen=True)
class ProtocolSpec:
    """A loaded, validated protocol file (expressions not yet evaluated).

    Build with :func:`load_protocol`; turn into arrays with :func:`expand`.
    ``raw`` is the mapping as written (after the quick overrides, if requested).
    """

    name: str
    title: str
    description: str
    analysis: str | None
    raw: dict[str, Any]
    source: str
    quick: bool = False
    readouts: tuple[Readout, ...] = field(default=())

    @property
    def sweep_names(self) -> tuple[str, ...]:
        """The sweep variables, in product order (first varies slowest)."""
        return tuple(self.raw.get("sweep") or {})


def protocol_path(name_or_path: str | Path) -> Path:
    """The file of a protocol: a path (a ``.yaml``/``.yml`` name or one with a directory
    part, returned as it is: :func:`load_protocol` says if it is missing), or NAME in
    ``config/protocols``."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or "/" in str(name_or_path) or os.sep in str(name_or_path):
        return p
    from ..resources import protocols_dir

    candidate = protocols_dir() / f"{name_or_path}.yaml"
    if candidate.is_file():
        return candidate
    raise ProtocolSpecError(
        f"no protocol {str(name_or_path)!r}: not a .yaml file and not one of "
        f"{', '.join(list_protocols()) or 'none'} (in {protocols_dir()})")


def list_protocols() -> list[str]:
    """Names of the protocols in ``config/protocols`` (sorted)."""
    from ..resources import protocols_dir

    d = protocols_dir()
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


def load_protocol(name_or_path: str | Path, quick: bool = False) -> ProtocolSpec:
    """Load and validate a protocol file.

    Args:
        name_or_path: a protocol name (``force_length``) or a path to a YAML file.
        quick: apply the file's ``quick`` overrides (fewer variants, shorter
            holds), for tests.

    Raises:
        ProtocolSpecError: unreadable or not UTF-8 file, invalid YAML or an invalid protocol;
            the message names the file and the offending key. The whole
            protocol is expanded once here (without keeping the arrays), so a
            spec that loads also expands.
    """
    from .yaml_files import load_yaml_mapping

    path = protocol_path(name_or_path)
    data = load_yaml_mapping(path, "protocol file", ProtocolSpecError)
    return spec_from_dict(data, source=str(path), default_name=path.stem, quick=quick)


def spec_from_dict(data: Any, source: str = "<dict>", default_name: str = "protocol",
                   quick: bool = False) -> ProtocolSpec:
    """Validate a protocol mapping (as :func:`load_protocol` reads it from YAML)."""
    if not isinstance(data, dict):
        raise ProtocolSpecError(f"{source}: a protocol must be a mapping of keys")
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ProtocolSpecError(
            f"{source}: unknown key(s) {', '.join(sorted(map(str, unknown)))} (allowed: "
            f"{', '.join(sorted(_TOP_KEYS))})")
    data = dict(data)
    if quick and data.get("quick"):
        q = data["quick"]
        if not isinstance(q, dict) or set(q) - {"vars", "sweep"}:
            raise ProtocolSpecError(f"{source}: quick must be a mapping with vars and/or sweep")
        for key in ("vars", "sweep"):
            if key in q:
                if not isinstance(q[key], dict):
                    raise ProtocolSpecError(f"{source}: quick.{key} must be a mapping")
                base = dict(data.get(key) or {})
                missing = set(q[key]) - set(base)
                if missing:
                    raise ProtocolSpecError(
                        f"{source}: quick.{key} overrides undefined {key} "
                        f"{', '.join(sorted(missing))}")
                base.update(q[key])
                data[key] = base
    for key in ("dt_s", "initial_length_nm", "segments"):
        if key not in data:
            raise ProtocolSpecError(f"{source}: missing required key {key!r}")
    segs = data["segments"]
    if not isinstance(segs, list) or not segs:
        raise ProtocolSpecError(f"{source}: segments must be a non-empty list")
    names: set[str] = set()
    for i, seg in enumerate(segs):
        where = f"{source}: segments[{i}]"
        if not isinstance(seg, dict):
            raise ProtocolSpecError(f"{where} must be a mapping")
        bad = set(seg) - _SEGMENT_KEYS
        if bad:
            raise ProtocolSpecError(
                f"{where}: unknown key(s) {', '.join(sorted(map(str, bad)))} (allowed: "
                f"{', '.join(sorted(_SEGMENT_KEYS))})")
        if "duration_s" not in seg:
            raise ProtocolSpecError(f"{where}: missing duration_s")
        modes = [m for m in LENGTH_MODES if m in seg]
        if len(modes) > 1:
            raise ProtocolSpecError(
                f"{where}: give at most one of {', '.join(LENGTH_MODES)} (found "
                f"{', '.join(modes)})")
        if "hold" in seg and seg["hold"] is not True:
            raise ProtocolSpecError(f"{where}: hold must be true (or left out)")
        if "settle" in seg and not isinstance(seg["settle"], bool):
            raise ProtocolSpecError(f"{where}: settle must be true or false")
        if "name" in seg:
            n = seg["name"]
            if not isinstance(n, str) or not n:
                raise ProtocolSpecError(f"{where}: name must be a non-empty string")
            if n in names:
                raise ProtocolSpecError(f"{where}: duplicate segment name {n!r}")
            names.add(n)
    if "f_act" not in segs[0]:
        raise ProtocolSpecError(f"{source}: segments[0] must set f_act (nothing to carry over)")
    sweep = data.get("sweep") or {}
    if not isinstance(sweep, dict):
        raise ProtocolSpecError(f"{source}: sweep must be a mapping of variable -> values")
    vars_ = data.get("vars") or {}
    if not isinstance(vars_, dict):
        raise ProtocolSpecError(f"{source}: vars must be a mapping of name -> value")
    for n in list(sweep) + list(vars_):
        if not isinstance(n, str) or not n.isidentifier():
            raise ProtocolSpecError(f"{source}: variable name {n!r} is not an identifier")
        if n in _FUNCTIONS:
            raise ProtocolSpecError(f"{source}: variable name {n!r} shadows a function")
    clash = set(sweep) & set(vars_)
    if clash:
        raise ProtocolSpecError(
            f"{source}: {', '.join(sorted(clash))} defined both in sweep and vars")
    params = data.get("params")
    if params is not None and not isinstance(params, dict):
        raise ProtocolSpecError(f"{source}: params must be a mapping (preset and fields)")
    if "t0" in data and "t0_segment" in data:
        raise ProtocolSpecError(f"{source}: give t0 or t0_segment, not both")
    readouts = _parse_readouts(data.get("readout") or [], names, source)
    spec = ProtocolSpec(
        name=str(data.get("name") or default_name), title=str(data.get("title") or ""),
        description=str(data.get("description") or ""),
        analysis=None if data.get("analysis") is None else str(data["analysis"]),
        raw=data, source=source, quick=quick, readouts=readouts)
    expand(spec, _validate_only=True)
    return spec


def _parse_readouts(items: Any, seg_names: set[str], source: str) -> tuple[Readout, ...]:
    if not isinstance(items, list):
        raise ProtocolSpecError(f"{source}: readout must be a list")
    out = []
    seen: set[str] = set()
    for i, r in enumerate(items):
        where = f"{source}: readout[{i}]"
        if not isinstance(r, dict):
            raise ProtocolSpecError(f"{where} must be a mapping")
        bad = set(r) - _READOUT_KEYS
        if bad:
            raise ProtocolSpecError(f"{where}: unknown key(s) {', '.join(sorted(map(str, bad)))}")
        for key in ("name", "quantity", "segment"):
            if key not in r:
                raise ProtocolSpecError(f"{where}: missing {key}")
        if r["name"] in seen:
            raise ProtocolSpecError(f"{where}: duplicate readout name {r['name']!r}")
        seen.add(r["name"])
        if r["quantity"] not in OUTPUT_COLUMNS:
            raise ProtocolSpecError(
                f"{where}: quantity {r['quantity']!r} is not one of {', '.join(OUTPUT_COLUMNS)}")
        if r["segment"] not in seg_names:
            raise ProtocolSpecError(f"{where}: no segment named {r['segment']!r}")
        reduce = r.get("reduce", "value")
        if reduce not in READOUT_REDUCTIONS:
            raise ProtocolSpecError(
                f"{where}: reduce {reduce!r} is not one of {', '.join(READOUT_REDUCTIONS)}")
        at = _point(r.get("at", 1.0), f"{where}.at")
        out.append(Readout(name=str(r["name"]), quantity=r["quantity"], segment=r["segment"],
                           at=at, reduce=reduce, description=str(r.get("description", ""))))
    return tuple(out)


def _point(value: Any, where: str) -> float:
    named = {"start": 0.0, "mid": 0.5, "end": 1.0}
    if isinstance(value, str) and value in named:
        return named[value]
    a = evaluate_expression(value, {}, where)
    if not 0.0 <= a <= 1.0:
        raise ProtocolSpecError(f"{where}: {value!r} must be start, mid, end or in [0, 1]")
    return a


# ------------------------------------------------------------------- expansion
@dataclass(frozen=True)
class SegmentSpan:
    """Where one segment of one variant lies: rows [start, stop) of the arrays."""

    name: str
    start: int
    stop: int
    mode: str

    @property
    def n_steps(self) -> int:
        """Number of steps in the segment."""
        return self.stop - self.start


@dataclass(frozen=True)
class Expansion:
    """All variants of a protocol as arrays (see the module docstring for sampling).

    Unpacks as the tuple ``(dt_s, t, f_act, cmd_length, labels)``.

    Attributes:
        dt_s: time step, s.
        t: (T,) time after each step minus t0, s.
        f_act: (T, N) activation of each step (fraction).
        cmd_length: (T, N) command length of each step, nm.
        labels: N variant labels (``"v_L0_per_s=-8, f_act=1"``).
        values: N dicts of the sweep values of each variant.
        n_steps: (N,) steps of each variant before padding.
        t0_s: the protocol time (from the start) that t = 0 marks, s.
        spans: per variant, the :class:`SegmentSpan` of each segment, in order.
        initial_length_nm: (N,) resting length before the first step, nm.
        params: N parameter sets (the overrides applied per variant).
        spec: the protocol.
    """

    dt_s: float
    t: np.ndarray
    f_act: np.ndarray
    cmd_length: np.ndarray
    labels: list[str]
    values: list[dict[str, float]]
    n_steps: np.ndarray
    t0_s: float
    spans: list[list[SegmentSpan]]
    initial_length_nm: np.ndarray
    params: list[HalfSarcomereParams]
    spec: ProtocolSpec

    def __iter__(self):
        return iter((self.dt_s, self.t, self.f_act, self.cmd_length, self.labels))

    @property
    def n_variants(self) -> int:
        """N, the number of variants (batch cells)."""
        return len(self.labels)

    def span(self, variant: int, segment: str) -> SegmentSpan:
        """The span of the named segment in a variant."""
        for s in self.spans[variant]:
            if s.name == segment:
                return s
        raise ProtocolSpecError(f"{self.spec.source}: no segment named {segment!r}")

    def row_at(self, variant: int, segment: str, at: float) -> int:
        """Row of the state at fraction ``at`` (0..1) through a segment of a variant."""
        s = self.span(variant, segment)
        row = s.start - 1 + int(round(at * s.n_steps))
        if row < 0:
            raise ProtocolSpecError(
                f"{self.spec.source}: {segment!r} at {at} lies before the first step")
        return row

    def variant(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t (s), f_act, cmd_length (nm)) of variant i, unpadded: for playing one variant."""
        n = int(self.n_steps[i])
        return self.t[:n].copy(), self.f_act[:n, i].copy(), self.cmd_length[:n, i].copy()


def _sweep_values(spec_sweep: Mapping[str, Any], source: str) -> list[tuple[str, list[float]]]:
    out = []
    for name, items in spec_sweep.items():
        where = f"{source}: sweep.{name}"
        if not isinstance(items, list):
            items = [items]
        values: list[float] = []
        for j, item in enumerate(items):
            if isinstance(item, dict):
                if set(item) != {"linspace"}:
                    raise ProtocolSpecError(
                        f"{where}[{j}]: a mapping item must be {{linspace: [start, stop, num]}}")
                ls = item["linspace"]
                if not isinstance(ls, list) or len(ls) != 3:
                    raise ProtocolSpecError(f"{where}[{j}]: linspace needs [start, stop, num]")
                a = evaluate_expression(ls[0], {}, f"{where}[{j}].linspace[0]")
                b = evaluate_expression(ls[1], {}, f"{where}[{j}].linspace[1]")
                num = ls[2]
                if isinstance(num, bool) or not isinstance(num, int) or num < 1:
                    raise ProtocolSpecError(
                        f"{where}[{j}]: linspace num {num!r} must be an integer >= 1")
                values.extend(float(v) for v in np.linspace(a, b, num))
            else:
                values.append(evaluate_expression(item, {}, f"{where}[{j}]"))
        unique: list[float] = []
        for v in values:
            if not any(abs(v - u) <= 1e-12 * max(1.0, abs(u)) for u in unique):
                unique.append(v)
        if not unique:
            raise ProtocolSpecError(f"{where}: no values")
        out.append((name, unique))
    return out


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def expand(spec: ProtocolSpec, scale: float = 1.0, _validate_only: bool = False) -> Expansion:
    """Every variant of a protocol as one batch of input arrays.

    Args:
        spec: from :func:`load_protocol`.
        scale: factor (> 0) on the duration of the segments marked ``settle:
            true`` (settling holds), rounded to whole steps and at least one
            step; 1 plays the protocol as written.

    Returns:
        An :class:`Expansion`; ``dt_s, t, f_act, cmd_length, labels = expand(spec)``.

    Raises:
        ProtocolSpecError: an expression fails, a duration is negative or rounds
            to no step, an activation leaves [0, 1], a length is not > 0, the
            parameters are invalid, or t0 differs between variants.
    """
    src = spec.source
    raw = spec.raw
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
        raise ProtocolSpecError(f"{src}: scale={scale!r} must be a number > 0")
    dt = evaluate_expression(raw["dt_s"], {}, f"{src}: dt_s")
    if not dt > 0:
        raise ProtocolSpecError(f"{src}: dt_s={dt!r} must be > 0 s")
    sweep = _sweep_values(raw.get("sweep") or {}, src)
    names = [n for n, _ in sweep]
    combos = list(itertools.product(*[vals for _, vals in sweep])) if sweep else [()]
    variants = []
    for combo in combos:
        env = dict(zip(names, combo))
        for vname, vexpr in (raw.get("vars") or {}).items():
            env[vname] = evaluate_expression(vexpr, env, f"{src}: vars.{vname}")
        variants.append(_expand_variant(spec, env, dt, scale))
    T = max(v["n"] for v in variants)
    N = len(variants)
    if T == 0:
        raise ProtocolSpecError(f"{src}: the protocol has no steps")
    t0s = [v["t0_steps"] for v in variants]
    if any(t != t0s[0] for t in t0s):
        raise ProtocolSpecError(
            f"{src}: t0 falls at different times in different variants ({t0s[0] * dt:g} s "
            f"and {max(t0s, key=lambda x: abs(x - t0s[0])) * dt:g} s); choose a t0 segment "
            f"whose start does not depend on the sweep")
    if _validate_only:
        return None  # type: ignore[return-value]
    fa = np.empty((T, N))
    cmd = np.empty((T, N))
    for i, v in enumerate(variants):
        n = v["n"]
        fa[:n, i], cmd[:n, i] = v["f_act"], v["cmd"]
        fa[n:, i], cmd[n:, i] = v["f_act"][-1], v["cmd"][-1]
    t0 = t0s[0] * dt
    t = (np.arange(T) + 1) * dt - t0
    labels = [", ".join(f"{n}={_fmt(x)}" for n, x in zip(names, combo)) or spec.name
              for combo in combos]
    return Expansion(
        dt_s=dt, t=t, f_act=fa, cmd_length=cmd, labels=labels,
        values=[dict(zip(names, combo)) for combo in combos],
        n_steps=np.array([v["n"] for v in variants]), t0_s=t0,
        spans=[v["spans"] for v in variants],
        initial_length_nm=np.array([v["L_init"] for v in variants]),
        params=[v["params"] for v in variants], spec=spec)


def _expand_variant(spec: ProtocolSpec, env: dict[str, float], dt: float,
                    scale: float) -> dict[str, Any]:
    src = spec.source
    raw = spec.raw
    params = _params(raw.get("params"), env, src)
    L = evaluate_expression(raw["initial_length_nm"], env, f"{src}: initial_length_nm")
    if not L > 0:
        raise ProtocolSpecError(f"{src}: initial_length_nm={L!r} must be > 0 nm")
    L_init = L
    fa_prev = None
    fa_parts, cmd_parts, spans = [], [], []
    row = 0
    for i, seg in enumerate(raw["segments"]):
        where = f"{src}: segments[{i}]" + (f" ({seg['name']})" if "name" in seg else "")
        dur = evaluate_expression(seg["duration_s"], env, f"{where}.duration_s")
        if dur < 0:
            raise ProtocolSpecError(f"{where}: duration_s={dur!r} must be >= 0 s")
        if seg.get("settle") and dur > 0:
            dur *= scale
            n = max(1, int(round(dur / dt)))
        else:
            n = int(round(dur / dt))
            if dur > 0 and n == 0:
                raise ProtocolSpecError(
                    f"{where}: duration_s={dur!r} is shorter than half a step (dt_s={dt!r})")
        fa0 = (evaluate_expression(seg["f_act"], env, f"{where}.f_act")
               if "f_act" in seg else fa_prev)
        fa1 = (evaluate_expression(seg["f_act_end"], env, f"{where}.f_act_end")
               if "f_act_end" in seg else fa0)
        for label, a in (("f_act", fa0), ("f_act_end", fa1)):
            if not 0.0 <= a <= 1.0:
                raise ProtocolSpecError(f"{where}: {label}={a!r} must be in [0, 1]")
        frac = np.arange(1, n + 1) / n if n else np.zeros(0)
        mode = next((m for m in LENGTH_MODES if m in seg), "hold")
        if mode == "hold":
            c = np.full(n, L)
        elif mode == "length_nm":
            L = evaluate_expression(seg["length_nm"], env, f"{where}.length_nm")
            c = np.full(n, L)
        elif mode == "ramp_to_nm":
            target = evaluate_expression(seg["ramp_to_nm"], env, f"{where}.ramp_to_nm")
            c = L + (target - L) * frac
            L = target if n else L
        else:
            v = evaluate_expression(seg["velocity_nm_per_s"], env, f"{where}.velocity_nm_per_s")
            c = L + v * dt * np.arange(1, n + 1)
            L = float(c[-1]) if n else L
        if n and not np.all(c > 0):
            raise ProtocolSpecError(
                f"{where}: the command reaches {float(c.min())!r} nm; lengths must be > 0")
        fa_parts.append(fa0 + (fa1 - fa0) * frac)
        cmd_parts.append(c)
        spans.append(SegmentSpan(name=str(seg.get("name", f"segment{i}")), start=row,
                                 stop=row + n, mode=mode))
        row += n
        fa_prev = fa1
    t0_steps = 0
    t0 = raw.get("t0")
    if "t0_segment" in raw:
        t0 = {"segment": raw["t0_segment"], "at": 0.0}
    if t0 is not None:
        if not isinstance(t0, dict) or "segment" not in t0 or set(t0) - {"segment", "at"}:
            raise ProtocolSpecError(f"{src}: t0 must be {{segment: NAME, at: 0..1}}")
        span = next((s for s in spans if s.name == t0["segment"]), None)
        if span is None:
            raise ProtocolSpecError(f"{src}: t0: no segment named {t0['segment']!r}")
        at = _point(t0.get("at", 0.0), f"{src}: t0.at")
        t0_steps = span.start + int(round(at * span.n_steps))
    return {"n": row, "f_act": np.concatenate(fa_parts), "cmd": np.concatenate(cmd_parts),
            "spans": spans, "t0_steps": t0_steps, "L_init": L_init, "params": params}


def _params(overrides: Mapping[str, Any] | None, env: Mapping[str, float],
            src: str) -> HalfSarcomereParams:
    data: dict[str, Any] = {}
    for key, value in (overrides or {}).items():
        if key in ("preset", "rate_set", "passive_mode", "description") or \
                isinstance(value, bool):  # a switch (off_state, ...): the params check it
            data[key] = value
        else:
            data[key] = evaluate_expression(value, env, f"{src}: params.{key}")
    try:
        return HalfSarcomereParams.from_dict(data)
    except ParameterError as exc:
        raise ProtocolSpecError(f"{src}: params: {exc}") from None


def describe(spec: ProtocolSpec) -> str:
    """A one-line summary: name, title, variants, duration."""
    e = expand(spec)
    return (f"{spec.name}: {spec.title or spec.description[:60]} "
            f"({e.n_variants} variant(s), {int(e.n_steps.max()) * e.dt_s:g} s)")
