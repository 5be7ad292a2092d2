"""The hopper as a Gymnasium environment, ``XbridgeHopper-v0``, single and vectorised.

Importing this module registers ``XbridgeHopper-v0`` (``gymnasium.make`` gives
:class:`XbridgeHopperEnv`; ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``
gives :class:`XbridgeHopperVectorEnv`). It needs ``gymnasium`` (1.x): ``pip install
'xbridge_ros[gym]'``. See docs/gym.md.

The task (one hopper, :mod:`.hopper`, with the cross-bridge muscle and its spindle, or
the Hill muscle: ``muscle="hill"``): the policy sets the muscle's activation; the body
runs the loop rule of :mod:`.loop` (1 kHz loop, the muscle's 10 model steps per loop
step), with the action held for ``frame_skip`` loop steps (default 10: a 100 Hz
controller). No reflex acts (the policy is the controller) and no floor step.

Action: ``Box(0, 1, (1,), float32)``, the activation. A NaN or infinite action raises
:class:`ActionError` (one line; nothing moves). An action outside [0, 1] is clipped to
it (default, ``out_of_range="clip"``; ``info["clipped"]`` says so) or refused with
:class:`ActionError` (``out_of_range="error"``).

Observation (``Box``, float64, 10 values, SI units):
    0 torso height above the floor, m; 1 torso vertical velocity, m/s (up +);
    2 leg extension, m; 3 leg extension velocity, m/s; 4 foot contact (0 or 1);
    5 fibre length, m; 6 fibre velocity over the last loop step, m/s (lengthening +);
    7 muscle force, N; 8 spindle Ia rate, spikes/s; 9 spindle II rate, spikes/s.

Reward (per env step, a hopping task): ``100 * max(0, foot clearance in m)`` at the end
of the step (the foot's height above the floor in cm, 0 in contact) minus
``effort_weight * activation`` (default 0.5: full activation for one step costs half a
centimetre of clearance).

Episodes: ``reset`` drops the hopper from ``initial_height_m`` (default 0.30 m) plus a
uniform offset of at most ``height_noise_m`` (default 0.02 m, from the env's seeded
generator; ``options={"initial_height_m": z}`` sets it exactly), at rest, the muscle at
rest and its spindle settled. The body is a vertical slide and cannot fall over, so
an episode never terminates; it is truncated after ``episode_s`` (default 2 s of
simulated time). A muscle fault (a non-finite force) raises :class:`.loop.LoopError`.

The vector form steps the N hoppers as one :class:`.batch.HopperBatch` (one muscle model
call for all N per loop step), with Gymnasium's default next-step autoreset; sub-env i
is seeded ``seed + i``, so it gives exactly (bit for bit) what a
``gymnasium.vector.SyncVectorEnv`` of N :class:`XbridgeHopperEnv` gives
(tests/test_gym_env.py).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
    from gymnasium.utils import seeding
    from gymnasium.vector import AutoresetMode, VectorEnv
except ImportError as exc:  # pragma: no cover - the optional dependency is missing
    raise ImportError("xbridge_ros.body.gym_env needs gymnasium 1.x: "
                      "pip install 'xbridge_ros[gym]'") from exc

from ..core.model import ModelInputError
from ..core.params import ParameterError
from .batch import MUSCLES, HopperBatch
from .loop import LoopConfig
from .muscles import HopperMuscle

__all__ = ["ENV_ID", "OBSERVATION_NAMES", "ActionError", "XbridgeHopperEnv",
           "XbridgeHopperVectorEnv"]

ENV_ID = "XbridgeHopper-v0"
#: The observation's entries, in order (units in the names).
OBSERVATION_NAMES = ("height_above_floor_m", "velocity_m_per_s", "leg_extension_m",
                     "leg_velocity_m_per_s", "contact", "fiber_length_m",
                     "fiber_velocity_m_per_s", "force_N", "ia_rate_spikes_per_s",
                     "ii_rate_spikes_per_s")
_OUT_OF_RANGE = ("clip", "error")


class ActionError(ModelInputError):
    """An action the environment refuses (NaN, infinite, or out of range with
    ``out_of_range="error"``)."""


def _observation_space() -> spaces.Box:
    low = np.full(len(OBSERVATION_NAMES), -np.inf)
    high = np.full(len(OBSERVATION_NAMES), np.inf)
    low[4], high[4] = 0.0, 1.0          # contact
    low[8] = low[9] = 0.0               # firing rates
    return spaces.Box(low, high, dtype=np.float64)



def _actions(action: Any, n: int, out_of_range: str) -> tuple[np.ndarray, np.ndarray]:
    """The activations (n,) of an action of n values, and which were clipped; a NaN,
    an infinity, a wrong size, or (``out_of_range="error"``) a value outside [0, 1]
    raises :class:`ActionError`."""
    try:
        a = np.array(action, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ActionError(f"action {action!r} is not a number") from None
    if a.size != n:
        raise ActionError(f"action has {a.size} values, need {n} (one activation per "
                          f"hopper)")
    if not np.all(np.isfinite(a)):
        i = int(np.argmax(~np.isfinite(a)))
        raise ActionError(f"action {a[i]!r} (hopper {i}) is not finite; an activation "
                          f"is a number in [0, 1]")
    out = (a < 0.0) | (a > 1.0)
    if np.any(out) and out_of_range == "error":
        i = int(np.argmax(out))
        raise ActionError(f"action {a[i]!r} (hopper {i}) is outside [0, 1] "
                          f"(out_of_range='error')")
    return np.clip(a, 0.0, 1.0), out


class _Task:
    """What the single and the vector env share: settings, a HopperBatch, observations,
    rewards, actions."""

    def __init__(self, n: int, muscle: str, frame_skip: int, episode_s: float,
                 initial_height_m: float, height_noise_m: float, effort_weight: float,
                 out_of_range: str, hopper_muscle: HopperMuscle | None,
                 model_path: str | None, backend: str) -> None:
        if muscle not in MUSCLES:
            raise ParameterError(f"muscle={muscle!r} is not 'crossbridge' or 'hill'")
        if isinstance(frame_skip, bool) or not isinstance(frame_skip, int) or frame_skip < 1:
            raise ParameterError(f"frame_skip={frame_skip!r} must be a whole number >= 1")
        for name, v, lo in (("episode_s", episode_s, 0.0), ("initial_height_m",
                            initial_height_m, 0.0), ("height_noise_m", height_noise_m, None),
                            ("effort_weight", effort_weight, None)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0 or (lo is not None and v <= lo):
                raise ParameterError(f"{name}={v!r} must be a finite number "
                                     f"{'> 0' if lo is not None else '>= 0'}")
        if height_noise_m >= initial_height_m:
            raise ParameterError(f"height_noise_m={height_noise_m!r} must be below "
                                 f"initial_height_m={initial_height_m!r} m")
        if out_of_range not in _OUT_OF_RANGE:
            raise ParameterError(f"out_of_range={out_of_range!r} is not 'clip' or 'error'")
        self.frame_skip = frame_skip
        self.initial_height_m = float(initial_height_m)
        self.height_noise_m = float(height_noise_m)
        self.effort_weight = float(effort_weight)
        self.out_of_range = out_of_range
        self.batch = HopperBatch(n, LoopConfig(duration_s=float(episode_s),
                                               initial_height_m=self.initial_height_m),
                                 muscle, hopper_muscle, model_path, backend, record=False)
        self.max_loop_steps = self.batch.configs[0].n_steps
        self.fiber_velocity = np.zeros(n)

    def actions(self, action: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The activations (n,) of an action (n, 1) or (1,), and which were clipped."""
        return _actions(action, n, self.out_of_range)

    def height(self, rng: np.random.Generator, options: dict[str, Any] | None) -> float:
        if options and "initial_height_m" in options:
            z = options["initial_height_m"]
            if isinstance(z, bool) or not isinstance(z, (int, float)) or not math.isfinite(z) \
                    or z <= 0:
                raise ParameterError(f"options initial_height_m={z!r} must be a finite "
                                     f"number > 0 m")
            return float(z)
        return self.initial_height_m + self.height_noise_m * float(rng.uniform(-1.0, 1.0))

    def advance(self, a: np.ndarray) -> None:
        """frame_skip loop steps of every hopper with the activations a held."""
        b = self.batch
        for _ in range(self.frame_skip):
            before = b.muscle_out["fiber_length_m"]
            b.step(a)
            self.fiber_velocity = (b.muscle_out["fiber_length_m"] - before) / b.loop_dt_s

    def observations(self) -> np.ndarray:
        b = self.batch
        mo = b.muscle_out
        obs = np.empty((b.n, len(OBSERVATION_NAMES)))
        for i, st in enumerate(b.readings):
            obs[i, 0] = st[1] - st[8]
            obs[i, 1] = st[2]
            obs[i, 2] = st[3]
            obs[i, 3] = st[4]
            obs[i, 4] = 1.0 if st[6] else 0.0
        obs[:, 5] = mo["fiber_length_m"]
        obs[:, 6] = self.fiber_velocity
        obs[:, 7] = mo["force"]
        obs[:, 8] = mo["ia_rate_spikes_per_s"]
        obs[:, 9] = mo["ii_rate_spikes_per_s"]
        return obs

    def rewards(self, a: np.ndarray) -> np.ndarray:
        clearance = np.array([st[5] for st in self.batch.readings])
        return 100.0 * np.maximum(0.0, clearance) - self.effort_weight * a

    def truncated(self) -> np.ndarray:
        return np.array([k >= self.max_loop_steps for k in self.batch.k])

    def reset(self, idx: list[int], heights: list[float]) -> None:
        self.batch.reset(idx, heights)
        self.fiber_velocity[idx] = 0.0


_DOC_ARGS = """
    Args:
        muscle: ``"crossbridge"`` (default: the cross-bridge MTU with its spindle) or
            ``"hill"`` (the matched Hill-type MTU with the same spindle).
        frame_skip: loop steps (1 ms each) per env step, the action held.
        episode_s: simulated time after which an episode is truncated, s.
        initial_height_m: torso height at reset, m.
        height_noise_m: half-width of the uniform random offset of that height, m.
        effort_weight: reward cost per unit of activation and env step.
        out_of_range: ``"clip"`` or ``"error"`` for actions outside [0, 1].
        hopper_muscle, model_path, backend: as :class:`.batch.HopperBatch`.
        render_mode: only None (no rendering).
"""


class XbridgeHopperEnv(gymnasium.Env):
    """``XbridgeHopper-v0``: one hopper (see the module docstring for the task).
    """ + _DOC_ARGS

    metadata = {"render_modes": []}

    def __init__(self, muscle: str = "crossbridge", frame_skip: int = 10,
                 episode_s: float = 2.0, initial_height_m: float = 0.30,
                 height_noise_m: float = 0.02, effort_weight: float = 0.5,
                 out_of_range: str = "clip", hopper_muscle: HopperMuscle | None = None,
                 model_path: str | None = None, backend: str = "auto",
                 render_mode: str | None = None) -> None:
        if render_mode is not None:
            raise ParameterError(f"render_mode={render_mode!r}: this environment does not "
                                 f"render (None only)")
        self._task = _Task(1, muscle, frame_skip, episode_s, initial_height_m, height_noise_m,
                           effort_weight, out_of_range, hopper_muscle, model_path, backend)
        self.observation_space = _observation_space()
        self.action_space = spaces.Box(0.0, 1.0, (1,), dtype=np.float32)
        self.render_mode = None
        self._needs_reset = True

    @property
    def batch(self) -> HopperBatch:
        """The one-hopper :class:`.batch.HopperBatch` underneath (read it)."""
        return self._task.batch

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        task = self._task
        task.reset([0], [task.height(self.np_random, options)])
        self._needs_reset = False
        return task.observations()[0], {"time_s": 0.0}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise ParameterError("step() before reset(): call reset() first")
        task = self._task
        a, clipped = task.actions(action, 1)
        task.advance(a)
        trunc = bool(task.truncated()[0])
        self._needs_reset = trunc
        info = {"activation": float(a[0]), "clipped": bool(clipped[0]),
                "time_s": task.batch.k[0] * task.batch.loop_dt_s}
        return (task.observations()[0], float(task.rewards(a)[0]), False, trunc, info)



def _without(actions: Any, again: np.ndarray, n: int) -> Any:
    """The actions with those of the sub-envs in ``again`` (being reset: they take none,
    next-step autoreset) set to 0."""
    if not again.size:
        return actions
    try:
        acts = np.array(actions, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        return actions  # _actions says what is wrong
    if acts.size == n:
        acts[again] = 0.0
    return acts


class XbridgeHopperVectorEnv(VectorEnv):
    """N hoppers of ``XbridgeHopper-v0`` as one batch (next-step autoreset).

    Args:
        num_envs: number of hoppers (>= 1).
        processes: 1 (default): the N hoppers in this process, one batch; P > 1: P worker
            processes (spawned), each with one batch of about N / P hoppers, stepped at
            the same time (CPython runs one batch's Python on one core: this uses P
            cores). The same numbers bit for bit as one process; :attr:`batch` is then
            not available. Call :meth:`close` to end the workers.
    """ + _DOC_ARGS

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, muscle: str = "crossbridge", frame_skip: int = 10,
                 episode_s: float = 2.0, initial_height_m: float = 0.30,
                 height_noise_m: float = 0.02, effort_weight: float = 0.5,
                 out_of_range: str = "clip", hopper_muscle: HopperMuscle | None = None,
                 model_path: str | None = None, backend: str = "auto",
                 render_mode: str | None = None, processes: int = 1) -> None:
        if render_mode is not None:
            raise ParameterError(f"render_mode={render_mode!r}: this environment does not "
                                 f"render (None only)")
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ParameterError(f"num_envs={num_envs!r} must be a whole number >= 1")
        if isinstance(processes, bool) or not isinstance(processes, int) \
                or not 1 <= processes <= num_envs:
            raise ParameterError(f"processes={processes!r} must be a whole number in "
                                 f"1..num_envs ({num_envs})")
        self.num_envs = num_envs
        self._out_of_range = out_of_range
        self._workers: _Workers | None = None
        self._task: _Task | None = None
        kw = dict(muscle=muscle, frame_skip=frame_skip, episode_s=episode_s,
                  initial_height_m=initial_height_m, height_noise_m=height_noise_m,
                  effort_weight=effort_weight, out_of_range=out_of_range,
                  hopper_muscle=hopper_muscle, model_path=model_path, backend=backend)
        if processes > 1:
            self._workers = _Workers(num_envs, processes, kw)
        else:
            self._task = _Task(num_envs, muscle, frame_skip, episode_s, initial_height_m,
                               height_noise_m, effort_weight, out_of_range, hopper_muscle,
                               model_path, backend)
        self.single_observation_space = _observation_space()
        self.single_action_space = spaces.Box(0.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = spaces.Box(
            np.tile(self.single_observation_space.low, (num_envs, 1)),
            np.tile(self.single_observation_space.high, (num_envs, 1)), dtype=np.float64)
        self.action_space = spaces.Box(0.0, 1.0, (num_envs, 1), dtype=np.float32)
        self.render_mode = None
        self._rngs = [seeding.np_random()[0] for _ in range(num_envs)]
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._started = False

    @property
    def batch(self) -> HopperBatch:
        """The :class:`.batch.HopperBatch` of the N hoppers (read it; one process only)."""
        if self._task is None:
            raise ParameterError("batch: the hoppers live in worker processes "
                                 "(processes > 1)")
        return self._task.batch

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(n)]
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ParameterError(f"seed: {len(seeds)} seeds for {n} environments")
        if self._workers is not None:
            obs = self._workers.reset(seeds, options)
            self._autoreset[:] = False
            self._started = True
            return obs, {}
        for i, s in enumerate(seeds):
            if s is not None:
                self._rngs[i] = seeding.np_random(s)[0]
        task = self._task
        task.reset(list(range(n)), [task.height(r, options) for r in self._rngs])
        self._autoreset[:] = False
        self._started = True
        return task.observations(), {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        if not self._started:
            raise ParameterError("step() before reset(): call reset() first")
        task = self._task
        n = self.num_envs
        again = np.flatnonzero(self._autoreset)
        if self._workers is not None:
            # validated and clipped here (an error raises before any worker moves)
            a, clipped = _actions(_without(actions, again, n), n, self._out_of_range)
            obs, rewards, trunc, _ = self._workers.step(a)
            clipped[again] = False
            self._autoreset = trunc.copy()
            return (obs, rewards, np.zeros(n, dtype=bool), trunc,
                    {"activation": a, "clipped": clipped})
        a, clipped = task.actions(_without(actions, again, n), n)
        task.advance(a)
        rewards = task.rewards(a)
        trunc = task.truncated()
        if again.size:
            idx = again.tolist()
            task.reset(idx, [task.height(self._rngs[i], None) for i in idx])
            rewards[again] = 0.0
            trunc[again] = False
            clipped[again] = False
        self._autoreset = trunc.copy()
        info = {"activation": a, "clipped": clipped}
        return task.observations(), rewards, np.zeros(n, dtype=bool), trunc, info

    def close_extras(self, **kwargs: Any) -> None:
        """End the worker processes (processes > 1)."""
        if self._workers is not None:
            self._workers.close()


def _worker_main(conn: Any, num_envs: int, kwargs: dict[str, Any]) -> None:
    """A worker of :class:`_Workers`: one XbridgeHopperVectorEnv (one process) of its
    sub-envs, driven over a pipe: ("reset", (seeds, options)), ("step", actions),
    ("close", None); answers ("ok", result) or ("error", exception)."""
    try:
        env = XbridgeHopperVectorEnv(num_envs, **kwargs)
    except Exception as exc:  # settings refused: the parent raises it
        conn.send(("error", exc))
        return
    conn.send(("ok", None))
    while True:
        cmd, arg = conn.recv()
        try:
            if cmd == "close":
                conn.send(("ok", None))
                return
            if cmd == "reset":
                res: Any = env.reset(seed=arg[0], options=arg[1])[0]
            else:
                obs, rew, _, trunc, info = env.step(arg)
                res = (obs, rew, trunc, info["clipped"])
            conn.send(("ok", res))
        except Exception as exc:
            conn.send(("error", exc))


class _Workers:
    """P spawned processes, each an XbridgeHopperVectorEnv of a contiguous group of the
    sub-envs; every call goes to all of them at once, then the answers are gathered."""

    def __init__(self, num_envs: int, processes: int, kwargs: dict[str, Any]) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        sizes = [num_envs // processes + (1 if i < num_envs % processes else 0)
                 for i in range(processes)]
        self.bounds = np.cumsum([0] + sizes)
        self.conns: list[Any] = []
        self.procs: list[Any] = []
        for k in sizes:
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_worker_main, args=(child, k, kwargs), daemon=True)
            p.start()
            child.close()
            self.conns.append(parent)
            self.procs.append(p)
        try:
            self._gather()
        except BaseException:
            self.close()
            raise

    def _gather(self) -> list[Any]:
        out, err = [], None
        for c in self.conns:
            try:
                status, res = c.recv()
            except EOFError:
                status, res = "error", ParameterError("a worker process of the vector "
                                                      "environment ended")
            if status == "error" and err is None:
                err = res
            out.append(res)
        if err is not None:
            raise err
        return out

    def _parts(self, x: Any) -> list[Any]:
        b = self.bounds
        return [x[b[i]:b[i + 1]] for i in range(len(self.conns))]

    def reset(self, seeds: list[int | None], options: dict[str, Any] | None) -> np.ndarray:
        for c, s in zip(self.conns, self._parts(seeds)):
            c.send(("reset", (list(s), options)))
        return np.concatenate(self._gather(), axis=0)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        acts = np.asarray(actions, dtype=np.float64).reshape(-1, 1)
        for c, a in zip(self.conns, self._parts(acts)):
            c.send(("step", a))
        parts = self._gather()
        return tuple(np.concatenate([p[j] for p in parts]) for j in range(4))  # type: ignore

    def close(self) -> None:
        for c, p in zip(self.conns, self.procs):
            try:
                if p.is_alive():
                    c.send(("close", None))
                    c.recv()
            except (EOFError, OSError, BrokenPipeError):
                pass
            p.join(timeout=10)
            if p.is_alive():
                p.terminate()
            c.close()
        self.conns, self.procs = [], []


def _register() -> None:
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=f"{__name__}:XbridgeHopperEnv",
                           vector_entry_point=f"{__name__}:XbridgeHopperVectorEnv")


_register()
