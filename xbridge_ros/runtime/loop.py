"""The muscle loop: the one object that runs a muscle's ticks (no rclpy).

muscle_node, the scripted recording (:mod:`xbridge_ros.recording.scripted`) and the
replay (:mod:`xbridge_ros.replay`) all run a :class:`MuscleLoop`, so a recording replays
bit-identically because the same code makes both, not a copy kept equal by tests.

One tick (:meth:`MuscleLoop.tick`): take the commands held (:class:`CommandSet`), then
read the clock; the :class:`StepScheduler` says how many model steps are due; they all
run with those commands; the outputs of the last step are the tick's outputs, in the
order of :attr:`MuscleLoop.output_keys` (:mod:`xbridge_ros.runtime.modes`). Callers
validate and store commands at any time (``loop.commands.set``); the loop picks them up
at the next tick, as ros2_controllers' command controllers do in ``update()``.

The muscle is a :class:`~xbridge_ros.core.driver.MuscleDriver`. In the plain length mode
(length, direct activation, no spindle) the loop steps the driver's bare
:class:`~xbridge_ros.core.model.HalfSarcomere` instead (bit-identical, and cheaper), and
the replay runs consecutive ticks as one :meth:`HalfSarcomere.run` call, which the model
guarantees gives the floats of stepping one at a time (tests/test_kernels.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..core.driver import MuscleDriver
from ..core.model import ModelInputError
from .commands import CommandSet
from .modes import is_plain_length_mode, mode_topics, published_outputs
from .scheduler import StepScheduler, TickPlan, TickRecord

#: Most model steps the replay expands into arrays at once (bounds its memory).
REPLAY_BLOCK_STEPS = 1_000_000
#: Raw outputs (beside the published ones) that :meth:`MuscleLoop.replay` returns:
#: total stress, active and passive stress (N m^-2), filament overlap (fraction).
RAW_OUTPUTS = ("force_stress", "force_active", "force_passive", "f_overlap")


class TickResult(NamedTuple):
    """What one tick did.

    Attributes:
        now_ns: the clock reading of the tick, ns.
        plan: the scheduler's plan (steps due, skipped, re-anchoring).
        steps: model steps run (0: nothing to publish).
        values: the outputs of the last step in :attr:`MuscleLoop.output_keys` order
            (empty when no step ran).
        unconverged: steps whose force balance (mtu) or force match (force mode) did not
            reach the solver tolerance.
        residual_N: the solver residual of the last step, N (NaN where there is none).
        error: why the model refused a step ("" if it did not; commands are validated
            on arrival, so this is defensive).
        record: the :class:`TickRecord` (built only when asked for and steps ran).
    """

    now_ns: int
    plan: TickPlan
    steps: int
    values: tuple = ()
    unconverged: int = 0
    residual_N: float = math.nan
    error: str = ""
    record: TickRecord | None = None


class _HalfSarcomereSteps:
    """The plain length mode: a bare HalfSarcomere (outputs :data:`BASE_OUTPUTS`)."""

    state_kind = "half_sarcomere"

    def __init__(self, driver: MuscleDriver) -> None:
        self.hs = driver.model

    def run(self, dt: float, n: int, cmds: Mapping[str, float]) -> tuple[Any, int, int, float]:
        step, f_act, length = self.hs.step, cmds["activation"], cmds["length_cmd_nm"]
        r, done = None, 0
        for _ in range(n):
            r = step(dt, f_act, length)
            done += 1
        return r, done, 0, math.nan

    def last(self) -> Any:
        return self.hs.last

    @staticmethod
    def published(r: Any, area_m2: float) -> tuple:
        return (r.force * area_m2 if area_m2 > 0 else r.force, r.f_bound, r.slack,
                r.hs_length)

    @staticmethod
    def raw(r: Any) -> tuple[float, float, float, float]:
        return r.force, r.force_active, r.force_passive, r.f_overlap

    def reset(self) -> None:
        self.hs.reset()

    def get_state(self) -> dict[str, Any]:
        return self.hs.get_state()

    def set_state(self, state: Mapping[str, Any], kind: str) -> None:
        # a driver state (recorded in the driver's form) holds the model's under "mech"
        self.hs.set_state(state["mech"] if kind == "driver" else state)

    @property
    def backend(self) -> str:
        return self.hs.backend


class _DriverSteps:
    """Any mode: the MuscleDriver itself."""

    state_kind = "driver"

    def __init__(self, driver: MuscleDriver, output_keys: tuple[str, ...]) -> None:
        self.driver = driver
        self._keys = output_keys
        cfg = driver.config
        self._mode, self._spindle = cfg.mode, cfg.spindle

    def run(self, dt: float, n: int, cmds: Mapping[str, float]) -> tuple[Any, int, int, float]:
        step = self.driver.step
        result = step(dt, cmds)  # the tick's commands; the driver holds them after
        done, bad = 1, 0 if result.get("converged", True) else 1
        for _ in range(n - 1):
            result = step(dt)
            done += 1
            if not result.get("converged", True):
                bad += 1
        return result, done, bad, result.get("residual_N", math.nan)

    def last(self) -> Any:
        return self.driver.last

    def published(self, r: Any, area_m2: float) -> tuple:
        out = published_outputs(r, self._mode, area_m2, self._spindle)
        return tuple(out[k] for k in self._keys)

    @staticmethod
    def raw(r: Any) -> tuple[float, float, float, float]:
        return (r["stress_N_per_m2"], r["force_active_N_per_m2"], r["force_passive_N_per_m2"],
                r["f_overlap"])

    def reset(self) -> None:
        self.driver.reset()

    def get_state(self) -> dict[str, Any]:
        return self.driver.get_state()

    def set_state(self, state: Mapping[str, Any], kind: str) -> None:
        if kind != "driver":
            raise ValueError(f"a {kind} state does not fit mode {self._mode}")
        state = dict(state)
        state["config"] = self.driver.config.to_dict()  # the same run, perhaps another backend
        self.driver.set_state(state)

    @property
    def backend(self) -> str:
        return self.driver.model.backend


class MuscleLoop:
    """One muscle's ticks: commands held, steps due on a clock, outputs of each tick.

    Args:
        driver: the muscle (its config gives the mode and thus the outputs).
        commands: the commands of the mode, validated on arrival and held.
        dt_s: model time step, s.
        area_m2: cross-section area that scales published force to N (0: stress,
            N m^-2); mtu mode publishes the tendon force in N whatever the area.
        max_catchup_steps: the most steps one tick runs; the rest are skipped.
        anchor_offset_ns: see :class:`StepScheduler` (half a step on the wall clock).
    """

    def __init__(self, driver: MuscleDriver, commands: CommandSet, dt_s: float, *,
                 area_m2: float = 0.0, max_catchup_steps: int = 1000,
                 anchor_offset_ns: int = 0) -> None:
        cfg = driver.config
        self.config = cfg
        self.driver = driver
        self.commands = commands
        self.dt_s = float(dt_s)
        #: Area that scales published force, m^2 (may change between ticks in length mode).
        self.area_m2 = float(area_m2)
        self.scheduler = StepScheduler(dt_s, max_catchup_steps, anchor_offset_ns)
        self.command_keys, self.output_keys = mode_topics(cfg.mode, cfg.activation,
                                                          cfg.spindle)
        self._steps: _HalfSarcomereSteps | _DriverSteps = (
            _HalfSarcomereSteps(driver) if is_plain_length_mode(cfg)
            else _DriverSteps(driver, self.output_keys))
        #: Ticks that ran steps (or tried to).
        self.ticks = 0
        #: Steps whose solver did not converge, since start.
        self.unconverged_steps = 0
        #: The most steps one tick ran.
        self.max_steps_per_tick = 0
        #: Steps run since start or the last reset (the next tick's first step index).
        self.steps_since_reset = 0
        self._pending_reset = 1

    # ------------------------------------------------------------------ ticks
    def tick(self, clock_ns: Callable[[], int], record: bool = False) -> TickResult:
        """Run the steps due now with the commands held; see the module docstring.

        Args:
            clock_ns: reads the clock, ns (called after the commands are taken: a
                command stored after that is for the next tick, whose clock reading is
                later than its arrival).
            record: also build the tick's :class:`TickRecord` (for recorders).
        """
        cmds = self.commands.snapshot()
        now_ns = clock_ns()
        plan = self.scheduler.plan(now_ns)
        if plan.n_steps == 0:
            return TickResult(now_ns, plan, 0)
        first = self.steps_since_reset
        steps = self._steps
        error, r, done, bad, residual = "", None, 0, 0, math.nan
        try:
            r, done, bad, residual = steps.run(self.dt_s, plan.n_steps, cmds)
        except ModelInputError as exc:
            error = f"model step refused: {exc}"
        self.ticks += 1
        self.unconverged_steps += bad
        if done == 0:
            return TickResult(now_ns, plan, 0, (), bad, residual, error)
        self.max_steps_per_tick = max(self.max_steps_per_tick, done)
        self.steps_since_reset = first + done
        rec = None
        if record:
            rec = TickRecord(first, done, cmds.get("activation", math.nan),
                             cmds.get("length_cmd_nm", math.nan), self._pending_reset,
                             now_ns, cmds)
        self._pending_reset = 0
        return TickResult(now_ns, plan, done, steps.published(r, self.area_m2), bad,
                          residual, error, rec)

    def reset(self, now_ns: int | None = None) -> None:
        """Back to the initial state: model at rest, initial commands, schedule forgotten
        (re-anchored at ``now_ns`` if given and non-zero, else at the next tick)."""
        self._steps.reset()
        self.steps_since_reset = 0
        self.commands.reset()
        self.scheduler.reset(now_ns)
        self._pending_reset = 1

    # ------------------------------------------------------------------ state
    @property
    def state_kind(self) -> str:
        """``half_sarcomere`` (plain length mode) or ``driver``: the form of :meth:`get_state`."""
        return self._steps.state_kind

    @property
    def backend(self) -> str:
        """The model backend in use, ``numpy`` or ``numba``."""
        return self._steps.backend

    def get_state(self) -> dict[str, Any]:
        """The muscle's state (:attr:`state_kind` form), for :meth:`set_state`."""
        return self._steps.get_state()

    def set_state(self, state: Mapping[str, Any], kind: str, steps_since_reset: int = 0) -> None:
        """Restore a state of form ``kind`` (``driver`` or ``half_sarcomere``); a driver
        state also fits the plain length mode. Raises ValueError, KeyError, TypeError or
        ModelInputError if it does not fit."""
        self._steps.set_state(state, kind)
        self.steps_since_reset = int(steps_since_reset)
        self._pending_reset = 0

    # ------------------------------------------------------------------ replay
    def replay(self, n_steps: np.ndarray, commands: Mapping[str, np.ndarray],
               reset: np.ndarray, area_m2: np.ndarray) -> dict[str, np.ndarray]:
        """Re-run recorded ticks: outputs per tick (published keys plus :data:`RAW_OUTPUTS`).

        Args:
            n_steps: steps of each tick.
            commands: driver command name -> per-tick value (the tick's commands).
            reset: per tick, whether the muscle was reset just before it.
            area_m2: per tick, the area the published force was scaled with, m^2.

        A tick of 0 steps reports the state's last outputs. Raises
        :class:`~xbridge_ros.core.model.ModelInputError` (with the tick index in
        ``args[1]``) if the model refuses a step.
        """
        T = len(n_steps)
        out = {k: np.empty(T, dtype=bool if k == "slack" else np.float64)
               for k in self.output_keys + RAW_OUTPUTS}
        if isinstance(self._steps, _HalfSarcomereSteps):
            self._replay_blocks(n_steps, commands, reset, area_m2, out)
            return out
        steps, dt = self._steps, self.dt_s
        names = tuple(commands)
        cols = tuple(commands[n] for n in names)
        for k in range(T):
            if reset[k]:
                steps.reset()
            n = int(n_steps[k])
            if n:
                try:
                    r = steps.run(dt, n, {nm: float(c[k]) for nm, c in zip(names, cols)})[0]
                except ModelInputError as exc:
                    raise ModelInputError(str(exc), k) from None
            else:
                r = steps.last()
            self._store(out, k, steps.published(r, float(area_m2[k])), steps.raw(r))
        return out

    def _store(self, out: dict[str, np.ndarray], k: int, values: Sequence[Any],
               raw: Sequence[float]) -> None:
        for key, v in zip(self.output_keys, values):
            out[key][k] = v
        for key, v in zip(RAW_OUTPUTS, raw):
            out[key][k] = v

    def _replay_blocks(self, n_steps: np.ndarray, commands: Mapping[str, np.ndarray],
                       reset: np.ndarray, area_m2: np.ndarray,
                       out: dict[str, np.ndarray]) -> None:
        """The plain length mode's replay: runs of ticks as one HalfSarcomere.run call."""
        hs, dt = self._steps.hs, self.dt_s
        f_act, cmd = commands["activation"], commands["length_cmd_nm"]
        n_steps = np.asarray(n_steps, dtype=np.int64)
        T = len(n_steps)
        stress = np.empty(T)
        k = 0
        while k < T:
            if reset[k]:
                hs.reset()
            # ticks k..j-1: no reset inside, at most REPLAY_BLOCK_STEPS steps (>= 1 tick)
            j, total = k + 1, n_steps[k]
            while j < T and not reset[j] and total + n_steps[j] <= REPLAY_BLOCK_STEPS:
                total += n_steps[j]
                j += 1
            counts = n_steps[k:j]
            ends = np.cumsum(counts) - 1
            keep = counts > 0
            if total:
                try:
                    r = hs.run(dt, np.repeat(f_act[k:j], counts), np.repeat(cmd[k:j], counts))
                except ModelInputError as exc:
                    raise ModelInputError(str(exc), k) from None
                for key, src in (("force_stress", "force"), ("force_active", "force_active"),
                                 ("force_passive", "force_passive"),
                                 ("f_overlap", "f_overlap"), ("bound_fraction", "f_bound"),
                                 ("slack", "slack"), ("hs_length", "hs_length")):
                    out[key][k:j][keep] = r[src][ends[keep]]
                stress[k:j][keep] = r["force"][ends[keep]]
            for i in np.flatnonzero(~keep):  # a tick of 0 steps: the state's last outputs
                last = hs.last
                self._store(out, k + i, self._steps.published(last, 0.0),
                            self._steps.raw(last))
                stress[k + i] = last.force
            k = j
        area = np.asarray(area_m2, dtype=np.float64)
        out["force"] = np.where(area > 0, stress * area, stress)
