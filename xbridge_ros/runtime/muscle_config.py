"""From muscle_node's parameter values to a runnable :class:`MuscleLoop` (no rclpy).

:func:`build_loop` takes the values of the parameters declared in
:mod:`xbridge_ros.ros.muscle_parameters` (a plain mapping: name -> value) and builds the
driver, the command set of the mode and the loop, or raises :class:`MuscleConfigError`
with one line that says which value is wrong. Keeping this ROS-free lets the scripted
recording, tests and other front ends build exactly the node's muscle.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from ..core.driver import ACTIVATIONS, MODES, DriverConfig, MuscleDriver
from ..core.model import ModelInputError, resolve_backend
from ..core.mtu import ISOMETRIC_STRESS_N_PER_M2, TENDON_KINDS, TendonParams
from ..core.params import HalfSarcomereParams, ParameterError, preset
from ..core.spindle import SpindleParams
from .commands import CommandRejected, CommandSet, CommandSpec
from .loop import Muscle, MuscleLoop

#: A muscle name: a ROS name token.
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")

#: Spindle gains exposed as parameters ``spindle_<field>`` (SpindleParams fields).
SPINDLE_GAIN_FIELDS = (
    "baseline_activation_bag", "baseline_activation_chain",
    "k_dynamic_bag_spikes_per_s_per_N_per_m2", "k_yank_bag_spikes_per_s_per_N_per_m2_per_s",
    "k_static_chain_spikes_per_s_per_N_per_m2", "ii_k_chain_spikes_per_s_per_N_per_m2",
    "ia_threshold_spikes_per_s", "ii_threshold_spikes_per_s")


class MuscleConfigError(ValueError):
    """The parameter values do not describe a runnable muscle; the message says why."""


def load_model_params(preset_name: str, params_file: str) -> HalfSarcomereParams:
    """The half-sarcomere parameters: ``params_file`` (YAML) if given, else the preset."""
    try:
        if params_file:
            return HalfSarcomereParams.from_yaml(params_file)
        return preset(preset_name)
    except ParameterError as exc:
        raise MuscleConfigError(str(exc)) from None


def spindle_params(v: Mapping[str, Any]) -> SpindleParams:
    """The spindle parameters: ``spindle_params_file`` if given, else the gain values."""
    path = v["spindle_params_file"]
    if not path:
        return SpindleParams().replace(
            **{f: float(v["spindle_" + f]) for f in SPINDLE_GAIN_FIELDS})
    from ..core.yaml_files import load_yaml_mapping

    data = load_yaml_mapping(path, "spindle_params_file", MuscleConfigError)
    try:
        return SpindleParams.from_dict(data)
    except (ParameterError, TypeError, ValueError) as exc:
        raise MuscleConfigError(f"spindle_params_file {path}: {exc}") from None


def driver_config(v: Mapping[str, Any], params: HalfSarcomereParams) -> DriverConfig:
    """The DriverConfig the values describe (mode, activation path, tendon, spindle)."""
    mode, act = v["mode"], v["activation_input"]
    if mode not in MODES:
        raise MuscleConfigError(f"parameter mode={mode!r} must be one of {', '.join(MODES)}")
    if act not in ACTIVATIONS:
        raise MuscleConfigError(f"parameter activation_input={act!r} must be one of "
                                f"{', '.join(ACTIVATIONS)}")
    area = float(v["cross_section_area_m2"])
    if mode == "mtu" and not area > 0:
        raise MuscleConfigError("mode mtu needs cross_section_area_m2 > 0 (fibre and "
                                "tendon forces balance in N)")
    spindle = bool(v["spindle_enabled"])
    tendon = None
    try:
        if mode == "mtu" and v["tendon_model"] != "none":
            if v["tendon_model"] not in TENDON_KINDS:
                raise MuscleConfigError(
                    f"parameter tendon_model={v['tendon_model']!r} must be one of "
                    f"{', '.join(TENDON_KINDS)}, none")
            fmax = float(v["tendon_max_isometric_force_N"]) or ISOMETRIC_STRESS_N_PER_M2 * area
            k = float(v["tendon_stiffness_N_per_m"])
            tendon = TendonParams(
                kind=v["tendon_model"], slack_length_m=float(v["tendon_slack_length_m"]),
                max_isometric_force_N=fmax,
                strain_at_max_isometric_force=float(v["tendon_strain_at_max_isometric_force"]),
                stiffness_N_per_m=k if k > 0 else None)
        return DriverConfig(
            mode=mode, activation=act, hs_params=params,
            initial_hs_length_nm=float(v["initial_length_nm"]), tendon=tendon,
            n_half_sarcomeres_in_series=float(v["n_half_sarcomeres_in_series"]),
            cross_section_area_m2=area if area > 0 else 1.0,
            k_on_per_M_per_s=float(v["calcium_k_on_per_M_per_s"]),
            k_off_per_s=float(v["calcium_k_off_per_s"]), spindle=spindle,
            spindle_params=spindle_params(v) if spindle else None,
            spindle_settle_s=float(v["spindle_settle_s"]) if spindle else 0.0,
            backend=resolve_backend("auto"))
    except (ParameterError, ModelInputError) as exc:
        raise MuscleConfigError(f"model: {exc}") from None


def command_specs(v: Mapping[str, Any], driver: MuscleDriver) -> list[CommandSpec]:
    """The accepted commands of the mode (topic, driver name, unit, range, initial)."""
    cfg = driver.config
    area = float(v["cross_section_area_m2"])
    if cfg.activation == "direct":
        specs = [CommandSpec("activation", "activation", "", 0.0, 1.0,
                             initial=float(v["initial_activation"]))]
    else:
        specs = [CommandSpec("calcium", "calcium_M", "mol/L", 0.0, 1.0,
                             initial=float(v["initial_calcium_M"]))]
    if cfg.mode == "length":
        specs.append(CommandSpec("length_cmd", "length_cmd_nm", "nm",
                                 float(v["length_cmd_min_nm"]), float(v["length_cmd_max_nm"]),
                                 initial=float(v["initial_length_nm"])))
    elif cfg.mode == "mtu":
        lo, hi = float(v["mtu_length_cmd_min_m"]), float(v["mtu_length_cmd_max_m"])
        if not lo < hi:
            raise MuscleConfigError(f"mtu_length_cmd_min_m={lo} must be < "
                                    f"mtu_length_cmd_max_m={hi}")
        specs.append(CommandSpec("mtu_length_cmd", "mtu_length_m", "m", lo, hi, lo_open=True,
                                 initial=driver.rest_mtu_length_m))
    else:
        specs.append(CommandSpec("force_cmd", "force_cmd", "N" if area > 0 else "N m^-2",
                                 0.0, math.inf))
    if cfg.spindle:
        specs += [CommandSpec("gamma_dynamic", "gamma_dynamic", "", 0.0, 1.0),
                  CommandSpec("gamma_static", "gamma_static", "", 0.0, 1.0)]
    return specs


def build_muscle(name: str, v: Mapping[str, Any], dt_s: float) -> Muscle:
    """One muscle of the values ``v`` (the per-muscle parameters), checked by one trial
    step of ``dt_s``. Raises MuscleConfigError naming the muscle (when it has a name)."""
    try:
        params = load_model_params(v["preset"], v["params_file"])
        try:
            driver = MuscleDriver(driver_config(v, params))
        except (ParameterError, ModelInputError) as exc:
            raise MuscleConfigError(f"model: {exc}") from None
        try:
            commands = CommandSet(command_specs(v, driver))
        except MuscleConfigError:
            raise
        except (ValueError, CommandRejected) as exc:
            raise MuscleConfigError(f"initial command: {exc}") from None
        try:  # a trial step with the initial commands (e.g. dt too long for the rates)
            saved = driver.get_state()
            driver.step(dt_s, commands.snapshot())
            driver.set_state(saved)
        except (ModelInputError, ParameterError) as exc:
            raise MuscleConfigError(f"model: {exc}") from None
    except MuscleConfigError as exc:
        if name:
            raise MuscleConfigError(f"muscle {name}: {exc}") from None
        raise
    return Muscle(name, driver, commands, float(v["cross_section_area_m2"]))


def check_muscle_names(names: Sequence[str]) -> tuple[str, ...]:
    """The ``muscles`` names, checked: distinct, each a ROS name token (letters, digits,
    underscores; not starting with a digit). Raises MuscleConfigError."""
    seen: set[str] = set()
    for n in names:
        if not _TOKEN.fullmatch(n):
            raise MuscleConfigError(
                f"parameter muscles: {n!r} is not a valid muscle name (letters, digits and "
                f"underscores, not starting with a digit: it names topics and parameters)")
        if n in seen:
            raise MuscleConfigError(f"parameter muscles: {n!r} is given twice")
        seen.add(n)
    return tuple(names)


#: The time step when no parameter set recommends one, s.
DEFAULT_DT_S = 0.001
#: The smallest time step, s.
MIN_DT_S = 1e-6


def auto_dt_s(muscles: Iterable[Mapping[str, Any]]) -> float:
    """``dt_s`` 0 (auto): the smallest ``recommended_dt_s`` of the muscles' parameter sets
    (presets fitted with fast rates ask for a small step), else :data:`DEFAULT_DT_S`."""
    rec = [getattr(load_model_params(m["preset"], m["params_file"]), "recommended_dt_s", 0.0)
           for m in muscles]
    rec = [r for r in rec if r and r > 0]
    return min(rec) if rec else DEFAULT_DT_S


def build_loop(v: Mapping[str, Any], *, sim_time: bool,
               muscles: Mapping[str, Mapping[str, Any]] | None = None) -> MuscleLoop:
    """The muscle loop the parameter values describe, each muscle checked by a trial step.

    Args:
        v: parameter name -> value (every parameter of muscle_node's table).
        sim_time: whether the node runs on ``/clock`` (the schedule's anchor then lies on
            the anchoring reading; on the wall clock half a step before it, so that tick
            jitter below half a step changes no step count).
        muscles: muscle name -> its per-muscle values (``v`` with its own overrides), in
            loop order; None or empty = one unnamed muscle of ``v``.

    Raises:
        MuscleConfigError: a value is invalid (the message names it, and the muscle).
    """
    values = dict(muscles) if muscles else {"": v}
    if muscles:
        check_muscle_names(list(muscles))
    dt = float(v["dt_s"])
    if dt == 0.0:  # auto: what the parameter sets ask for
        dt = auto_dt_s(values.values())
    elif dt < MIN_DT_S:
        raise MuscleConfigError(f"parameter dt_s={dt!r} must be 0 (auto) or >= {MIN_DT_S} s")
    built = [build_muscle(name, mv, dt) for name, mv in values.items()]
    return MuscleLoop(built, dt, max_catchup_steps=int(v["max_catchup_steps"]),
                      anchor_offset_ns=0 if sim_time else int(round(dt * 5e8)))
