"""One interface that steps one muscle in any mode (ROS-free): :class:`MuscleDriver`.

Units: half-sarcomere lengths nm, fibre/MTU/tendon lengths m, forces N, stresses
N m^-2, calcium mol/L, time s, firing rates spikes/s.

A :class:`DriverConfig` chooses

* ``mode``: ``"length"`` (the command is the half-sarcomere length, nm: the
  thesis model as before), ``"mtu"`` (the command is the muscle-tendon length,
  m; :class:`~xbridge_ros.core.mtu.MuscleTendonUnit`) or ``"force"`` (the
  command is a force, N; :class:`~xbridge_ros.core.force_control.ForceControlledHalfSarcomere`);
* ``activation``: ``"direct"`` (command ``activation``, fraction 0..1) or
  ``"calcium"`` (command ``calcium_M``, mol/L, through
  :class:`~xbridge_ros.core.activation.CalciumActivation`; within a step the
  activation is advanced first and the mechanics then use its end value);
* ``spindle``: a :class:`~xbridge_ros.core.spindle.Spindle` in parallel with the
  fibre (commands ``gamma_dynamic``, ``gamma_static``, 0..1). It is stretched
  with the half-sarcomere's *commanded* length in length mode and with the
  fibre's actual half-sarcomere length in the mtu and force modes (the distance
  between its attachments).

:meth:`MuscleDriver.step` takes a mapping of named commands. A command not in
the mapping keeps its last value (the held value; initial values in
:meth:`MuscleDriver.initial_commands`), so a node can pass only what changed;
an unknown name raises :class:`~xbridge_ros.core.model.ModelInputError`. It
returns a flat ``dict`` keyed by :meth:`MuscleDriver.output_names`.

Force in N is ``stress * cross_section_area_m2`` (in mtu mode the tendon force,
equal to the fibre force to solver tolerance). With the default area of 1 m^2,
forces in N are numerically the stresses in N m^-2. In ``length`` mode with
``direct`` activation and no spindle the outputs are exactly (bit for bit) those
of :meth:`HalfSarcomere.step`.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import validation as check
from .activation import DEFAULT_K_OFF_PER_S, DEFAULT_K_ON_PER_M_PER_S, CalciumActivation
from .force_control import ForceControlledHalfSarcomere
from .model import HalfSarcomere, ModelInputError
from .mtu import MuscleTendonUnit, TendonParams
from .params import HalfSarcomereParams, ParameterError, preset
from .spindle import Spindle, SpindleParams

__all__ = ["ACTIVATIONS", "MODES", "DriverConfig", "MuscleDriver"]

#: Mechanical modes of :class:`DriverConfig`.
MODES = ("length", "mtu", "force")
#: Activation paths of :class:`DriverConfig`.
ACTIVATIONS = ("direct", "calcium")

_MODE_COMMAND = {"length": "length_cmd_nm", "mtu": "mtu_length_m", "force": "force_cmd"}
_ACT_COMMAND = {"direct": "activation", "calcium": "calcium_M"}
_COMMON_OUT = ("time_s", "force", "stress_N_per_m2", "force_active_N_per_m2",
               "force_passive_N_per_m2", "bound_fraction", "f_overlap", "f_act", "slack",
               "hs_length_nm", "hs_cmd_length_nm", "fiber_length_m")
_MODE_OUT = {
    "length": (),
    "mtu": ("mtu_length_m", "tendon_length_m", "tendon_force_N", "tendon_strain",
            "tendon_slack", "residual_N", "converged", "n_trials"),
    "force": ("force_cmd", "residual_N", "velocity_nm_per_s", "at_length_limit",
              "converged", "n_trials"),
}
_FRACTIONS = ("activation", "gamma_dynamic", "gamma_static")
_LENGTH_UNITS = {"length_cmd_nm": "nm", "mtu_length_m": "m"}
_SPINDLE_OUT = ("ia_rate_spikes_per_s", "ii_rate_spikes_per_s", "bag_force_N_per_m2",
                "chain_force_N_per_m2")


def _positive(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or v <= 0:
        raise ParameterError(f"{name}={v!r} must be a finite number > 0")
    return float(v)


@dataclass(frozen=True)
class DriverConfig:
    """What one muscle is and how it is driven (units in every name).

    Attributes:
        mode: ``"length"``, ``"mtu"`` or ``"force"`` (see the module docstring).
        activation: ``"direct"`` or ``"calcium"``.
        hs_params: half-sarcomere parameters, or a preset name (stored as given;
            :meth:`params` resolves it).
        initial_hs_length_nm: resting half-sarcomere length, nm (None: L0).
        tendon: series tendon of the mtu mode (None: no tendon, the MTU length
            maps straight onto the fibre). Ignored in the other modes (must be None).
        n_half_sarcomeres_in_series: half-sarcomeres in series in the fibre (> 0).
        cross_section_area_m2: fibre cross-sectional area, m^2 (> 0; force N = stress * area).
        k_on_per_M_per_s: calcium on-rate, M^-1 s^-1 (calcium activation).
        k_off_per_s: calcium off-rate, s^-1 (calcium activation).
        spindle: add a muscle spindle.
        spindle_params: its parameters (None: :class:`SpindleParams` defaults).
        spindle_settle_s: isometric settling of the spindle at construction and
            reset, s (its docs suggest 3 s to load its resting cross-bridges; 0: none).
        backend: model backend, ``"auto"``, ``"numpy"`` or ``"numba"``.
    """

    mode: str = "length"
    activation: str = "direct"
    hs_params: HalfSarcomereParams | str = "thesis"
    initial_hs_length_nm: float | None = None
    tendon: TendonParams | None = None
    n_half_sarcomeres_in_series: float = 1.0
    cross_section_area_m2: float = 1.0
    k_on_per_M_per_s: float = DEFAULT_K_ON_PER_M_PER_S
    k_off_per_s: float = DEFAULT_K_OFF_PER_S
    spindle: bool = False
    spindle_params: SpindleParams | None = None
    spindle_settle_s: float = 0.0
    backend: str = "auto"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ParameterError(f"mode={self.mode!r} is not one of {', '.join(MODES)}")
        if self.activation not in ACTIVATIONS:
            raise ParameterError(
                f"activation={self.activation!r} is not one of {', '.join(ACTIVATIONS)}")
        self.params()  # validates a preset name
        if self.initial_hs_length_nm is not None:
            _positive("initial_hs_length_nm", self.initial_hs_length_nm)
        if self.tendon is not None:
            if not isinstance(self.tendon, TendonParams):
                raise ParameterError(f"tendon={self.tendon!r} is not a TendonParams or None")
            if self.mode != "mtu":
                raise ParameterError(f"a tendon needs mode='mtu' (mode={self.mode!r})")
        _positive("n_half_sarcomeres_in_series", self.n_half_sarcomeres_in_series)
        _positive("cross_section_area_m2", self.cross_section_area_m2)
        _positive("k_on_per_M_per_s", self.k_on_per_M_per_s)
        if isinstance(self.k_off_per_s, bool) or not isinstance(self.k_off_per_s, (int, float)) \
                or not math.isfinite(self.k_off_per_s) or self.k_off_per_s < 0:
            raise ParameterError(f"k_off_per_s={self.k_off_per_s!r} must be finite and >= 0")
        if not isinstance(self.spindle, bool):
            raise ParameterError(f"spindle={self.spindle!r} must be True or False")
        if self.spindle_params is not None and not isinstance(self.spindle_params,
                                                              SpindleParams):
            raise ParameterError(f"spindle_params={self.spindle_params!r} is not a "
                                 f"SpindleParams or None")
        s = self.spindle_settle_s
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s) \
                or s < 0:
            raise ParameterError(f"spindle_settle_s={s!r} must be finite and >= 0 s")

    def params(self) -> HalfSarcomereParams:
        """The half-sarcomere parameter set (a preset name resolved)."""
        p = self.hs_params
        if isinstance(p, str):
            return preset(p)
        if not isinstance(p, HalfSarcomereParams):
            raise ParameterError(f"hs_params={p!r} is not a HalfSarcomereParams or preset")
        return p

    def replace(self, **changes: Any) -> DriverConfig:
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe dict (nested parameter sets as dicts; a preset name stays a string)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, HalfSarcomereParams):
                v = v.to_dict()
            elif isinstance(v, TendonParams):
                v = dataclasses.asdict(v)
            elif isinstance(v, SpindleParams):
                v = v.to_dict()
            out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DriverConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`ParameterError`."""
        d = dict(data)
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ParameterError(f"unknown driver setting(s): {', '.join(sorted(unknown))}")
        if isinstance(d.get("hs_params"), Mapping):
            d["hs_params"] = HalfSarcomereParams.from_dict(d["hs_params"])
        if isinstance(d.get("tendon"), Mapping):
            d["tendon"] = TendonParams(**d["tendon"])
        if isinstance(d.get("spindle_params"), Mapping):
            d["spindle_params"] = SpindleParams.from_dict(d["spindle_params"])
        return cls(**d)


class MuscleDriver:
    """Steps one muscle in the mode its :class:`DriverConfig` names, with one interface.

    Args:
        config: the configuration (default: length mode, direct activation, thesis).

    Example::

        drv = MuscleDriver(DriverConfig(mode="mtu", tendon=TendonParams.degroote2016(
            1e-3, 1.62), n_half_sarcomeres_in_series=5000, cross_section_area_m2=1e-5))
        out = drv.step(1e-3, {"activation": 1.0, "mtu_length_m": drv.rest_mtu_length_m})
        out["force"], out["fiber_length_m"], out["tendon_length_m"]
    """

    def __init__(self, config: DriverConfig | None = None) -> None:
        cfg = DriverConfig() if config is None else config
        if not isinstance(cfg, DriverConfig):
            raise ParameterError(f"config={cfg!r} is not a DriverConfig")
        self._cfg = cfg
        p = cfg.params()
        self._p = p
        self._area = float(cfg.cross_section_area_m2)
        self._to_m = float(cfg.n_half_sarcomeres_in_series) * 1e-9
        L_init = p.optimal_length_nm if cfg.initial_hs_length_nm is None \
            else float(cfg.initial_hs_length_nm)
        self._L_init = L_init
        if cfg.mode == "length":
            self._mech: Any = HalfSarcomere(p, cfg.initial_hs_length_nm, backend=cfg.backend)
            self._model = self._mech
        elif cfg.mode == "mtu":
            self._mech = MuscleTendonUnit(p, cfg.tendon, cfg.n_half_sarcomeres_in_series,
                                          cfg.cross_section_area_m2, cfg.initial_hs_length_nm,
                                          backend=cfg.backend)
            self._model = self._mech.model
        else:
            self._mech = ForceControlledHalfSarcomere(
                p, cfg.initial_hs_length_nm, cross_section_area_m2=cfg.cross_section_area_m2,
                backend=cfg.backend)
            self._model = self._mech.model
        self._act = CalciumActivation(cfg.k_on_per_M_per_s, cfg.k_off_per_s) \
            if cfg.activation == "calcium" else None
        self._spindle = Spindle(cfg.spindle_params, L_init) if cfg.spindle else None
        self._cmd_names = (_ACT_COMMAND[cfg.activation], _MODE_COMMAND[cfg.mode]) + (
            ("gamma_dynamic", "gamma_static") if cfg.spindle else ())
        self._out_names = (_COMMON_OUT + _MODE_OUT[cfg.mode]
                           + (("calcium_M",) if self._act is not None else ())
                           + (_SPINDLE_OUT if cfg.spindle else ()))
        self.reset()

    # ------------------------------------------------------------- accessors
    @property
    def config(self) -> DriverConfig:
        """The configuration."""
        return self._cfg

    @property
    def params(self) -> HalfSarcomereParams:
        """The half-sarcomere parameter set."""
        return self._p

    @property
    def model(self) -> HalfSarcomere:
        """The underlying half-sarcomere model (read it; step through the driver)."""
        return self._model

    @property
    def time_s(self) -> float:
        """Model time since reset, s."""
        return self._model.time_s

    @property
    def step_count(self) -> int:
        """Driver steps since reset."""
        return self._steps

    @property
    def rest_mtu_length_m(self) -> float:
        """MTU length with the fibre at its resting length and the tendon at slack, m."""
        slack = self._cfg.tendon.slack_length_m if self._cfg.tendon is not None else 0.0
        return self._L_init * self._to_m + slack

    @property
    def command_names(self) -> tuple[str, ...]:
        """The command names :meth:`step` accepts in this mode (units in the module doc)."""
        return self._cmd_names

    @property
    def output_names(self) -> tuple[str, ...]:
        """The keys of the dict :meth:`step` returns, in a fixed order."""
        return self._out_names

    @property
    def commands(self) -> dict[str, float]:
        """The held command values (what a step without that command uses)."""
        return dict(self._held)

    @property
    def last(self) -> dict[str, Any]:
        """The outputs of the last step (of the rest state after reset)."""
        return dict(self._last)

    def initial_commands(self) -> dict[str, float]:
        """Held commands after reset: activation/calcium/gammas/force 0, lengths at rest."""
        init = {"activation": 0.0, "calcium_M": 0.0, "length_cmd_nm": self._L_init,
                "mtu_length_m": self.rest_mtu_length_m, "force_cmd": 0.0,
                "gamma_dynamic": 0.0, "gamma_static": 0.0}
        return {k: init[k] for k in self._cmd_names}

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Back to rest: model, activation, spindle (settled if configured), held commands."""
        self._mech.reset()
        if self._act is not None:
            self._act.reset()
        if self._spindle is not None:
            self._spindle.reset()
            if self._cfg.spindle_settle_s > 0:
                self._spindle.settle(self._cfg.spindle_settle_s, 1e-3, self._L_init)
        self._held = self.initial_commands()
        self._steps = 0
        self._last = self._rest_outputs()

    def get_state(self) -> dict[str, Any]:
        """Everything :meth:`set_state` needs to continue bit-identically (deep copies)."""
        return copy.deepcopy({
            "config": self._cfg.to_dict(), "mech": self._mech.get_state(),
            "activation": self._act.get_state() if self._act is not None else None,
            "spindle": self._spindle.get_state() if self._spindle is not None else None,
            "held": self._held, "steps": self._steps, "last": self._last})

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore a state from :meth:`get_state` of a driver with the same config."""
        if state["config"] != self._cfg.to_dict():
            raise ModelInputError("state was saved by a driver with a different config")
        s = copy.deepcopy(dict(state))
        self._mech.set_state(s["mech"])
        if self._act is not None:
            self._act.set_state(s["activation"])
        if self._spindle is not None:
            self._spindle.set_state(s["spindle"])
        self._held = s["held"]
        self._steps = int(s["steps"])
        self._last = s["last"]

    # ------------------------------------------------------------------- step
    def _commands(self, commands: Mapping[str, Any]) -> dict[str, float]:
        held = dict(self._held)
        for name, value in commands.items():
            if name not in held:
                raise ModelInputError(
                    f"unknown command {name!r} for mode={self._cfg.mode!r}, "
                    f"activation={self._cfg.activation!r}; commands are "
                    f"{', '.join(self._cmd_names)}")
            label = f"command {name}"
            if name in _FRACTIONS:
                v = check.fraction(value, label, allow_bool=False)
            elif name in _LENGTH_UNITS:
                v = check.length(value, label, _LENGTH_UNITS[name], allow_bool=False)
            elif name == "calcium_M":
                v = check.concentration_M(value, label, allow_bool=False)
            else:
                v = check.finite(value, label, allow_bool=False)
            held[name] = v
        return held

    def step(self, dt_s: float, commands: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Advance by dt_s (s) with the given commands (others held); returns the outputs.

        Args:
            dt_s: time step, s.
            commands: name -> value for any of :attr:`command_names`: ``activation``
                (0..1), ``calcium_M`` (mol/L, >= 0), ``length_cmd_nm`` (nm),
                ``mtu_length_m`` (m), ``force_cmd`` (N, >= 0 meaningful; 0 releases to
                zero load), ``gamma_dynamic`` / ``gamma_static`` (0..1).

        Returns:
            dict keyed by :attr:`output_names`. Invalid input raises
            :class:`ModelInputError` and leaves the state untouched.
        """
        cmd = self._commands(commands or {})
        cfg = self._cfg
        act_saved = None
        if self._act is not None:
            act_saved = self._act.get_state()
            a = self._act.step(dt_s, cmd["calcium_M"])
            fa = a.f_act
        else:
            fa = cmd["activation"]
        try:
            out = self._step_mech(dt_s, fa, cmd)
            if self._spindle is not None:
                L_sp = cmd["length_cmd_nm"] if cfg.mode == "length" else out["hs_length_nm"]
                sp = self._spindle.step(dt_s, L_sp, cmd["gamma_dynamic"], cmd["gamma_static"])
        except Exception:
            if act_saved is not None:
                self._act.set_state(act_saved)
            raise
        if self._act is not None:
            out["calcium_M"] = cmd["calcium_M"]
        if self._spindle is not None:
            _spindle_outputs(out, sp)
        self._held = cmd
        self._steps += 1
        self._last = out
        return dict(out)

    @property
    def held_block_covered(self) -> bool:
        """True when :meth:`run_held` runs its steps as blocks: direct activation, and
        length mode or mtu mode without a tendon (no per-step solver: every step converges)."""
        cfg = self._cfg
        return cfg.activation == "direct" and (
            cfg.mode == "length" or (cfg.mode == "mtu" and cfg.tendon is None))

    def run_held(self, dt_s: float, n_steps: int,
                 commands: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """``n_steps`` steps of dt_s (s): the commands (others held) apply from the first
        and are held for all; returns the last step's outputs.

        Exactly (bit for bit, outputs and final state) :meth:`step` (dt_s, commands)
        followed by n_steps - 1 :meth:`step` (dt_s). Where :attr:`held_block_covered`
        (direct activation; length mode, or mtu mode without a tendon) the fibre runs
        as one :meth:`HalfSarcomere.run_held` and the spindle as one :meth:`Spindle.run_held`
        on the fibre's lengths of each step; otherwise (calcium activation, force
        mode, a tendon's per-step force balance) it is that loop of :meth:`step`.
        Invalid commands raise :class:`ModelInputError` before any step.
        """
        n = int(n_steps)
        if n < 1:
            raise ModelInputError(f"n_steps={n_steps!r} must be >= 1")
        if not self.held_block_covered:
            out = self.step(dt_s, commands)
            for _ in range(n - 1):
                out = self.step(dt_s)
            return out
        cmd = self._commands(commands or {})
        fa = cmd["activation"]
        if self._cfg.mode == "length":
            L = cmd["length_cmd_nm"]
            r, _ = self._mech.run_held(dt_s, fa, L, n)
            out = self._mech_outputs(r, cmd)
            L_sp: Any = np.full(n, L)
        else:
            r, L_sp = self._mech.run_held(dt_s, fa, cmd["mtu_length_m"], n)
            out = self._mech_outputs(r, cmd)
        if self._spindle is not None:
            _spindle_outputs(out, self._spindle.run_held(
                dt_s, L_sp, cmd["gamma_dynamic"], cmd["gamma_static"]))
        self._held = cmd
        self._steps += n
        self._last = out
        return dict(out)

    def _step_mech(self, dt_s: float, fa: float, cmd: dict[str, float]) -> dict[str, Any]:
        mode = self._cfg.mode
        if mode == "length":
            return self._mech_outputs(self._mech.step(dt_s, fa, cmd["length_cmd_nm"]), cmd)
        if mode == "mtu":
            return self._mech_outputs(self._mech.step(dt_s, fa, cmd["mtu_length_m"]), cmd)
        return self._mech_outputs(self._mech.step_force_N(dt_s, fa, cmd["force_cmd"]), cmd)

    def _mech_outputs(self, r: Any, cmd: dict[str, float]) -> dict[str, Any]:
        """The outputs of a step result of the mechanics of this mode."""
        mode, A, to_m = self._cfg.mode, self._area, self._to_m
        if mode == "length":
            return {"time_s": r.time_s, "force": r.force * A, "stress_N_per_m2": r.force,
                    "force_active_N_per_m2": r.force_active,
                    "force_passive_N_per_m2": r.force_passive, "bound_fraction": r.f_bound,
                    "f_overlap": r.f_overlap, "f_act": r.f_act, "slack": r.slack,
                    "hs_length_nm": r.hs_length, "hs_cmd_length_nm": r.cmd_length,
                    "fiber_length_m": r.hs_length * to_m}
        if mode == "mtu":
            return {"time_s": r.time_s, "force": r.force_N, "stress_N_per_m2": r.stress_N_per_m2,
                    "force_active_N_per_m2": r.force_active_N_per_m2,
                    "force_passive_N_per_m2": r.force_passive_N_per_m2,
                    "bound_fraction": r.f_bound, "f_overlap": r.f_overlap, "f_act": r.f_act,
                    "slack": r.fiber_slack, "hs_length_nm": r.hs_length_nm,
                    "hs_cmd_length_nm": r.hs_cmd_length_nm, "fiber_length_m": r.fiber_length_m,
                    "mtu_length_m": r.mtu_length_m, "tendon_length_m": r.tendon_length_m,
                    "tendon_force_N": r.tendon_force_N, "tendon_strain": r.tendon_strain,
                    "tendon_slack": r.tendon_slack, "residual_N": r.residual_N,
                    "converged": r.converged, "n_trials": r.n_trials}
        return {"time_s": r.time_s, "force": r.force_N, "stress_N_per_m2": r.force_N_per_m2,
                "force_active_N_per_m2": r.force_active_N_per_m2,
                "force_passive_N_per_m2": r.force_passive_N_per_m2,
                "bound_fraction": r.f_bound, "f_overlap": r.f_overlap, "f_act": r.f_act,
                "slack": r.slack, "hs_length_nm": r.hs_length_nm,
                "hs_cmd_length_nm": r.cmd_length_nm, "fiber_length_m": r.hs_length_nm * to_m,
                "force_cmd": cmd["force_cmd"], "residual_N": r.residual_N_per_m2 * A,
                "velocity_nm_per_s": r.velocity_nm_per_s,
                "at_length_limit": r.at_length_limit, "converged": r.converged,
                "n_trials": r.n_trials}

    def _rest_outputs(self) -> dict[str, Any]:
        """The outputs of the rest state (what :attr:`last` holds after reset)."""
        r = self._model.last
        A, to_m = self._area, self._to_m
        out: dict[str, Any] = {
            "time_s": r.time_s, "force": r.force * A, "stress_N_per_m2": r.force,
            "force_active_N_per_m2": r.force_active, "force_passive_N_per_m2": r.force_passive,
            "bound_fraction": r.f_bound, "f_overlap": r.f_overlap, "f_act": r.f_act,
            "slack": r.slack, "hs_length_nm": r.hs_length, "hs_cmd_length_nm": r.cmd_length,
            "fiber_length_m": r.hs_length * to_m}
        mode = self._cfg.mode
        if mode == "mtu":
            t = self._cfg.tendon
            LT = t.slack_length_m if t is not None else 0.0
            FT = t.force_N(LT) if t is not None else out["force"]
            out.update(mtu_length_m=self.rest_mtu_length_m, tendon_length_m=LT,
                       tendon_force_N=FT, tendon_strain=0.0, tendon_slack=t is not None,
                       residual_N=out["force"] - FT, converged=True, n_trials=0)
            if t is not None:
                out["force"] = FT
        elif mode == "force":
            out.update(force_cmd=0.0, residual_N=out["force"], velocity_nm_per_s=0.0,
                       at_length_limit=False, converged=True, n_trials=0)
        if self._act is not None:
            out["calcium_M"] = 0.0
        if self._spindle is not None:
            _spindle_outputs(out, self._spindle.last)
        return {k: out[k] for k in self._out_names}


def _spindle_outputs(out: dict[str, Any], sp: Any) -> None:
    """Add a spindle's outputs (a SpindleOutput) to a driver output dict."""
    out["ia_rate_spikes_per_s"] = sp.ia_rate_spikes_per_s
    out["ii_rate_spikes_per_s"] = sp.ii_rate_spikes_per_s
    out["bag_force_N_per_m2"] = sp.bag_force
    out["chain_force_N_per_m2"] = sp.chain_force
