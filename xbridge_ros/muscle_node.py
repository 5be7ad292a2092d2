"""muscle_node: the half-sarcomere model as a live ROS 2 sensor/actuator.

The node steps one :class:`~xbridge_ros.core.driver.MuscleDriver` in the mode its
parameters choose (``mode``: length | mtu | force; ``activation_input``: direct |
calcium; ``spindle_enabled``). In the default (length, direct, no spindle) it
subscribes ``activation`` and ``length_cmd`` (std_msgs/Float64; fraction 0..1 and
half-sarcomere length in nm); publishes once per tick that ran steps ``force``
(std_msgs/Float64, N m^-2, or N when ``cross_section_area_m2`` > 0),
``bound_fraction`` (Float64), ``slack`` (std_msgs/Bool) and ``hs_length`` (Float64,
nm). Other modes replace ``activation`` by ``calcium`` (mol/L) and ``length_cmd`` by
``mtu_length_cmd`` (m) or ``force_cmd`` (in the unit of ``force``), add
``fiber_length``/``tendon_length`` (m, mtu) and, with the spindle, take
``gamma_dynamic``/``gamma_static`` (0..1) and publish ``spindle/ia_rate`` and
``spindle/ii_rate`` (spikes/s); see :func:`mode_topics`. Service ``~/reset``
(std_srvs/Trigger); ``~/record`` (std_srvs/SetBool) starts and stops an MCAP recording
(:mod:`xbridge_ros.node_recording`). All topic names are relative, so a namespace or
remapping places many muscles in one graph. See docs/muscle_node.md.

Timing: a tick at ``publish_rate_hz`` runs the model steps that are due on the node
clock (wall time, or ``/clock`` under ``use_sim_time``; see :mod:`xbridge_ros.scheduler`),
all with the commands held at the start of the tick, and then publishes the outputs of
the last step once. The tick comes from a thread of the node's own on the wall clock
(``tick_source`` auto/thread, :class:`~xbridge_ros.ticker.WallTicker`; it starts when the
node is first spun) or from an rclpy timer (``tick_source`` timer, and always under
``use_sim_time``, where ticks follow ``/clock``). Ticks, services, parameter changes and
recorder writes hold one lock, so they never interleave; a command callback stores its
value without it (one dict store, which the tick copies: both atomic under the GIL).

Command holding (the sentence of the docs): every model step of a tick uses the
commands (activation or calcium, length, MTU length or force, gammas) of the latest
valid messages received before that tick started; a message arriving while a tick
runs takes effect at the next tick.

Recording hooks: objects added with :meth:`MuscleNode.add_recorder` receive every
received command, every applied :class:`~xbridge_ros.scheduler.TickRecord` and every
published output, each with the node clock time in ns, and are closed on shutdown.
"""

from __future__ import annotations

import functools
import math
import statistics
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool, Float64
from std_srvs.srv import SetBool, Trigger

from . import __version__
from .core.driver import ACTIVATIONS, MODES, DriverConfig, MuscleDriver
from .core.model import HalfSarcomere, ModelInputError, resolve_backend
from .core.mtu import ISOMETRIC_STRESS_N_PER_M2, TENDON_KINDS, TendonParams
from .core.params import HalfSarcomereParams, ParameterError, preset, preset_names
from .core.spindle import SpindleParams
from .node_process import run_node
from .node_recording import (
    BASE_OUTPUTS,
    OUTPUT_TYPES,
    McapRecorder,
    free_path,
    is_plain_length_mode,
    published_outputs,
    run_metadata,
)
from .recording import RecordingError
from .scheduler import (
    CommandRejected,
    CommandSet,
    CommandSpec,
    StepScheduler,
    ThrottledReporter,
    TickRecord,
)
from .ticker import WallTicker

NODE_NAME = "muscle"
#: Values of the ``executor`` parameter.
EXECUTORS = ("auto", "single_threaded", "events")
#: Values of the ``tick_source`` parameter.
TICK_SOURCES = ("auto", "thread", "timer")
#: Minimum time between two warnings of the same kind, s.
WARN_INTERVAL_S = 1.0
_RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE,
                "best_effort": ReliabilityPolicy.BEST_EFFORT}
#: Tick statistics kept for the shutdown summary (most recent ticks).
_STATS_LEN = 200_000


class NodeStartupError(RuntimeError):
    """The node's parameters do not describe a runnable muscle; the message says why."""


class MuscleRecorder(Protocol):
    """What :meth:`MuscleNode.add_recorder` expects (the MCAP recorder implements it).

    All ``t_ns`` are node clock times, ns.
    """

    def on_command(self, t_ns: int, topic: str, value: float, accepted: bool,
                   reason: str) -> None:
        """A command message arrived on a command topic (``activation``, ``length_cmd``...)."""

    def on_tick_applied(self, record: TickRecord) -> None:
        """A tick ran ``record.n_steps`` steps (called before its outputs are published)."""

    def on_outputs(self, t_ns: int, outputs: dict[str, Any]) -> None:
        """The outputs of the last step of a tick were published (output key -> value,
        see :func:`xbridge_ros.node_recording.published_outputs`)."""

    def close(self) -> None:
        """The node shuts down; flush and close (must be idempotent)."""


def _float_range(lo: float, hi: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


def _int_range(lo: int, hi: int) -> list[IntegerRange]:
    return [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]


#: name -> (default, description with units, range list or None, read_only,
#: additional_constraints). The single source for the declarations and the docs.
PARAMETERS: dict[str, tuple[Any, str, list | None, bool, str]] = {
    "dt_s": (0.001, "model time step, s; each tick runs floor(clock elapsed / dt) - "
             "steps done so far", _float_range(1e-6, 0.1), True, ""),
    "publish_rate_hz": (1000.0, "timer (tick) rate on the node clock, Hz; every tick that "
                        "ran steps publishes once; may change at runtime",
                        _float_range(0.1, 50000.0), False, ""),
    "preset": ("thesis", "model parameter preset, used when params_file is empty", None, True,
               "one of: " + ", ".join(preset_names())),
    "params_file": ("", "YAML file of model parameters (HalfSarcomereParams.from_yaml); "
                    "empty = use preset", None, True, "path or empty"),
    "initial_length_nm": (1160.0, "half-sarcomere length and length command at start and "
                          "after ~/reset, nm", _float_range(1.0, 10000.0), True,
                          "within [length_cmd_min_nm, length_cmd_max_nm]"),
    "initial_activation": (0.0, "activation held at start and after ~/reset, fraction",
                           _float_range(0.0, 1.0), True, ""),
    "cross_section_area_m2": (0.0, "0 = publish force as stress, N m^-2; > 0 = publish "
                              "stress * area, N; may change at runtime",
                              _float_range(0.0, 1.0), False, ""),
    "qos_depth": (10, "history depth (KEEP_LAST) of all command and output topics, messages",
                  _int_range(1, 10000), True, ""),
    "qos_reliability": ("reliable", "reliability of all command and output topics", None, True,
                        "reliable | best_effort"),
    "max_catchup_steps": (1000, "the most model steps one tick may run; steps due beyond it "
                          "are skipped, counted and warned about; may change at runtime",
                          _int_range(1, 10_000_000), False, ""),
    "length_cmd_min_nm": (500.0, "smallest accepted length command, nm; may change at runtime",
                          _float_range(1.0, 10000.0), False, "< length_cmd_max_nm"),
    "length_cmd_max_nm": (2500.0, "largest accepted length command, nm; may change at runtime",
                          _float_range(1.0, 10000.0), False, "> length_cmd_min_nm"),
    "record_path": ("", "MCAP recording (*.mcap file, else a rosbag2 directory) made from "
                    "start-up; empty = record only on ~/record (then to <cwd>/<node>_<UTC "
                    "time>.mcap)", None, True, "path or empty"),
    "executor": ("auto", "rclpy executor of the muscle_node process: single_threaded "
                 "(SingleThreadedExecutor), events (rclpy's experimental EventsExecutor: "
                 "takes commands in C++ at a fraction of the CPU; wall clock only, refused "
                 "under use_sim_time) or auto (events on the wall clock, single_threaded "
                 "under use_sim_time)", None, True, " | ".join(EXECUTORS)),
    "tick_source": ("auto", "what drives the ticks: thread (a thread of the node's own "
                    "sleeping to each wall-clock deadline: the least CPU), timer (an rclpy "
                    "timer on the node clock) or auto (thread on the wall clock, timer "
                    "under use_sim_time); thread is refused under use_sim_time", None,
                    True, " | ".join(TICK_SOURCES)),
    # ---- modes (docs/muscle_node.md "Modes")
    "mode": ("length", "what the length-side command is: length = half-sarcomere length "
             "(length_cmd, nm); mtu = muscle-tendon length (mtu_length_cmd, m) through a "
             "series tendon; force = force (force_cmd, unit of force) with the length "
             "following", None, True, " | ".join(MODES)),
    "activation_input": ("direct", "direct = activation topic (fraction); calcium = "
                         "calcium topic (mol/L) through thin-filament on/off kinetics",
                         None, True, " | ".join(ACTIVATIONS)),
    "initial_calcium_M": (0.0, "calcium held at start and after ~/reset, mol/L (calcium "
                          "input)", _float_range(0.0, 1.0), True, ""),
    "calcium_k_on_per_M_per_s": (1.0e6, "calcium on-rate of the activation kinetics, "
                                 "M^-1 s^-1", _float_range(1e-3, 1e12), True, "> 0"),
    "calcium_k_off_per_s": (20.0, "calcium off-rate of the activation kinetics, s^-1",
                            _float_range(0.0, 1e6), True, ""),
    "n_half_sarcomeres_in_series": (1.0, "half-sarcomeres in series in the fibre "
                                    "(fibre length = n * hs_length); mtu mode",
                                    _float_range(1.0, 1e9), True, ""),
    "tendon_model": ("degroote2016", "series tendon of mtu mode: linear, degroote2016 "
                     "(exponential force-strain curve) or none (rigid: the MTU length maps "
                     "onto the fibre)", None, True, "linear | degroote2016 | none"),
    "tendon_slack_length_m": (0.001, "tendon slack length, m (mtu mode)",
                              _float_range(1e-9, 10.0), True, "> 0"),
    "tendon_stiffness_N_per_m": (0.0, "linear tendon stiffness, N m^-1; 0 = "
                                 "tendon_max_isometric_force_N / (strain at it * slack "
                                 "length)", _float_range(0.0, 1e12), True, ""),
    "tendon_max_isometric_force_N": (0.0, "force at which the tendon strain is "
                                     "tendon_strain_at_max_isometric_force, N; 0 = the "
                                     "fibre's, 1.62e5 N m^-2 * cross_section_area_m2",
                                     _float_range(0.0, 1e9), True, ""),
    "tendon_strain_at_max_isometric_force": (0.049, "tendon strain at the max isometric "
                                             "force (0.049: OpenSim's default)",
                                             _float_range(1e-4, 1.0), True, "> 0"),
    "mtu_length_cmd_min_m": (0.0, "accepted mtu_length_cmd must be > this, m",
                             _float_range(0.0, 100.0), True, "< mtu_length_cmd_max_m"),
    "mtu_length_cmd_max_m": (1.0, "largest accepted mtu_length_cmd, m",
                             _float_range(1e-9, 100.0), True, "> mtu_length_cmd_min_m"),
    "spindle_enabled": (False, "add a muscle spindle (gamma_dynamic, gamma_static in; "
                        "spindle/ia_rate, spindle/ii_rate out)", None, True, ""),
    "spindle_settle_s": (3.0, "isometric settling of the spindle at start and on ~/reset, "
                         "s (loads its resting cross-bridges; costs ~0.12 s of CPU per s)",
                         _float_range(0.0, 60.0), True, ""),
    "spindle_params_file": ("", "YAML/JSON file of SpindleParams fields; empty = defaults "
                            "with the spindle_* gains below (a file overrides them)", None,
                            True, "path or empty"),
}

#: Spindle gains exposed as parameters ``spindle_<field>``: SpindleParams field ->
#: (description, range). Defaults are SpindleParams' (docs/spindle.md gives the sources).
_SPINDLE_GAINS = {
    "baseline_activation_bag": ("activation of the bag fiber without gamma drive, "
                                "fraction", _float_range(0.0, 1.0)),
    "baseline_activation_chain": ("activation of the chain fiber without gamma drive, "
                                  "fraction", _float_range(0.0, 1.0)),
    "k_dynamic_bag_spikes_per_s_per_N_per_m2": ("Ia dynamic gain on bag force, "
                                                "spikes/s per N m^-2", _float_range(0.0, 1.0)),
    "k_yank_bag_spikes_per_s_per_N_per_m2_per_s": ("Ia gain on positive bag yank, spikes/s "
                                                   "per N m^-2 s^-1", _float_range(0.0, 1.0)),
    "k_static_chain_spikes_per_s_per_N_per_m2": ("Ia static gain on chain force, spikes/s "
                                                 "per N m^-2", _float_range(0.0, 1.0)),
    "ii_k_chain_spikes_per_s_per_N_per_m2": ("II gain on chain force, spikes/s per N m^-2",
                                             _float_range(0.0, 1.0)),
    "ia_threshold_spikes_per_s": ("Ia recruitment threshold, spikes/s",
                                  _float_range(0.0, 1000.0)),
    "ii_threshold_spikes_per_s": ("II recruitment threshold, spikes/s",
                                  _float_range(0.0, 1000.0)),
}
for _f, (_desc, _rng) in _SPINDLE_GAINS.items():
    PARAMETERS["spindle_" + _f] = (float(SpindleParams.__dataclass_fields__[_f].default),
                                   _desc + " (spindle_enabled, no spindle_params_file)",
                                   _rng, True, "")
del _f, _desc, _rng


def mode_topics(mode: str, activation_input: str, spindle: bool
                ) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(command topics, output topics) of a mode, relative names, in order.

    Args:
        mode: ``length``, ``mtu`` or ``force``.
        activation_input: ``direct`` or ``calcium``.
        spindle: whether the spindle is enabled.
    """
    cmds = ("activation" if activation_input == "direct" else "calcium",
            {"length": "length_cmd", "mtu": "mtu_length_cmd", "force": "force_cmd"}[mode])
    outs = BASE_OUTPUTS + (("fiber_length", "tendon_length") if mode == "mtu" else ())
    if spindle:
        cmds += ("gamma_dynamic", "gamma_static")
        outs += ("spindle/ia_rate", "spindle/ii_rate")
    return cmds, outs


class MuscleNode(Node):
    """The virtual muscle node (see the module docstring and docs/muscle_node.md).

    Args:
        node_name: ROS node name (default ``muscle``).
        destroy_on_error: destroy the node before raising NodeStartupError.
        **kwargs: passed to :class:`rclpy.node.Node` (``context``, ``namespace``,
            ``cli_args``, ``parameter_overrides``, ...).

    Raises:
        NodeStartupError: a parameter is invalid (the node is destroyed first).
    """

    def __init__(self, node_name: str = NODE_NAME, *, destroy_on_error: bool = True,
                 **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        try:
            self._setup()
        except NodeStartupError:
            if destroy_on_error:  # the executable exits instead (see node_process)
                self.destroy_node()
            raise

    # ------------------------------------------------------------------ set-up
    def _declare(self) -> dict[str, Any]:
        values = {}
        for name, (default, desc, rng, read_only, constraints) in PARAMETERS.items():
            d = ParameterDescriptor(name=name, description=desc, read_only=read_only,
                                    additional_constraints=constraints)
            if rng and isinstance(rng[0], FloatingPointRange):
                d.floating_point_range = rng
            elif rng:
                d.integer_range = rng
            try:
                values[name] = self.declare_parameter(name, default, d).value
            except InvalidParameterTypeException as exc:
                hint = " (write floats with a decimal point, e.g. 1160.0)" \
                    if isinstance(default, float) else ""
                raise NodeStartupError(f"parameter {name}: {exc}{hint}") from None
            except (InvalidParameterValueException, ParameterException) as exc:
                raise NodeStartupError(f"parameter {name}: {exc}") from None
        return values

    def _setup(self) -> None:
        v = self._declare()
        self._dt_s = float(v["dt_s"])
        self._initial_length = float(v["initial_length_nm"])
        self._initial_activation = float(v["initial_activation"])
        self._area = float(v["cross_section_area_m2"])
        self._params = self._load_model_params(v["preset"], v["params_file"])
        if v["qos_reliability"] not in _RELIABILITY:
            raise NodeStartupError(
                f"parameter qos_reliability={v['qos_reliability']!r} must be one of "
                f"{', '.join(_RELIABILITY)}")
        if v["executor"] not in EXECUTORS:
            raise NodeStartupError(f"parameter executor={v['executor']!r} must be one of "
                                   f"{', '.join(EXECUTORS)}")
        if v["executor"] == "events" and self._use_sim_time():
            raise NodeStartupError("parameter executor='events' works on the wall clock "
                                   "only; use single_threaded with use_sim_time")
        #: The executor :func:`main` spins the node with: ``single_threaded`` or
        #: ``events`` (``auto`` resolved: events on the wall clock, where the tick thread
        #: then shares the interpreter with an executor that takes each command in C++;
        #: with the SingleThreadedExecutor a 1 kHz command stream costs ~0.15 ms of
        #: Python per message and doubles the tick jitter).
        self.executor_kind = str(v["executor"])
        if self.executor_kind == "auto":
            self.executor_kind = "single_threaded" if self._use_sim_time() else "events"
        if v["tick_source"] not in TICK_SOURCES:
            raise NodeStartupError(f"parameter tick_source={v['tick_source']!r} must be one "
                                   f"of {', '.join(TICK_SOURCES)}")
        if v["tick_source"] == "thread" and self._use_sim_time():
            raise NodeStartupError("parameter tick_source='thread' ticks on the wall clock "
                                   "only; use timer (or auto) with use_sim_time")
        #: What drives the ticks: "thread" (WallTicker) or "timer" (rclpy timer).
        self.tick_source = ("timer" if v["tick_source"] == "timer" or self._use_sim_time()
                            else "thread")
        #: Held by ticks, services, parameter changes and recorder writes (the tick
        #: thread and the executor's callbacks run concurrently).
        self._lock = threading.RLock()
        #: The exception that stopped the tick thread, or None.
        self.tick_error: BaseException | None = None
        self._mode, self._act_input = v["mode"], v["activation_input"]
        self._spindle = bool(v["spindle_enabled"])
        if self._mode not in MODES:
            raise NodeStartupError(f"parameter mode={self._mode!r} must be one of "
                                   f"{', '.join(MODES)}")
        if self._act_input not in ACTIVATIONS:
            raise NodeStartupError(f"parameter activation_input={self._act_input!r} must be "
                                   f"one of {', '.join(ACTIVATIONS)}")
        self._driver = self._make_driver(v)
        try:
            self._cmd = CommandSet(self._command_specs(v))
        except (ValueError, CommandRejected) as exc:
            raise NodeStartupError(f"initial command: {exc}") from None
        try:  # a trial step with the initial commands (e.g. dt too long for the rates)
            saved = self._driver.get_state()
            self._driver.step(self._dt_s, self._cmd.snapshot())
            self._driver.set_state(saved)
        except (ModelInputError, ParameterError) as exc:
            raise NodeStartupError(f"model: {exc}") from None
        self._config = self._driver.config
        # the plain length mode steps the driver's half-sarcomere directly (fast path)
        self._hs: HalfSarcomere | None = None
        if is_plain_length_mode(self._config):
            self._hs, self._driver = self._driver.model, None
        # on the wall clock the anchor lies half a step before the first tick (see
        # StepScheduler): tick jitter below half a step then changes no step count
        self._sched = StepScheduler(
            self._dt_s, v["max_catchup_steps"],
            anchor_offset_ns=0 if self._use_sim_time() else int(round(self._dt_s * 5e8)))

        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(v["qos_depth"]),
                         reliability=_RELIABILITY[v["qos_reliability"]],
                         durability=DurabilityPolicy.VOLATILE)
        self._recorders: list[MuscleRecorder] = []
        self._pending_reset = 1
        self._steps_since_reset = 0
        self.ticks = 0
        #: Driver steps whose force balance did not converge (mtu and force modes).
        self.unconverged_steps = 0
        self.max_steps_per_tick = 0
        self._tick_intervals_ns: deque[int] = deque(maxlen=_STATS_LEN)
        self._tick_work_ns: deque[int] = deque(maxlen=_STATS_LEN)
        self._last_tick_mono: int | None = None
        self._closed = False

        log = self.get_logger()
        self._warn_skip = ThrottledReporter(WARN_INTERVAL_S, log.warning)
        self._warn_clock = ThrottledReporter(WARN_INTERVAL_S, log.warning)
        # warning, like every other reporter: rclpy refuses two severities from one call site
        self._warn_model = ThrottledReporter(WARN_INTERVAL_S, log.warning)

        cmd_topics, out_topics = mode_topics(self._mode, self._act_input, self._spindle)
        # output key -> (publisher, message); published in this order
        self._pubs: dict[str, tuple[Any, Any]] = {}
        for key in out_topics:
            typ = Bool if OUTPUT_TYPES[key] == OUTPUT_TYPES["slack"] else Float64
            self._pubs[key] = (self.create_publisher(typ, key, qos), typ())
        self._pub_force = self._pubs["force"][0]
        self._pub_keys = tuple(self._pubs)
        self._pub_list = tuple(self._pubs.values())
        self._warn_cmd: dict[str, ThrottledReporter] = {}
        for topic in cmd_topics:
            self._warn_cmd[topic] = ThrottledReporter(WARN_INTERVAL_S, log.warning)
            self.create_subscription(Float64, topic, self._command_callback(topic), qos)
        self.create_service(Trigger, "~/reset", self._locked(self._on_reset))
        self._clock = self.get_clock()
        if self.tick_source == "thread":
            # the node's wall clock (ROS_TIME without sim time = the system clock,
            # CLOCK_REALTIME) read without rclpy's Time object: the cheaper tick
            self._now_ns = time.time_ns
        else:
            self._now_ns = lambda: self._clock.now().nanoseconds
        period_ns = int(round(1e9 / float(v["publish_rate_hz"])))
        self._start_timer = None
        if self.tick_source == "thread":
            self._timer = WallTicker(period_ns, self._on_timer, self._lock,
                                     on_error=self._on_tick_error,
                                     name=f"{self.get_name()}_tick")
            # the thread starts when an executor first spins the node (like a timer)
            self._start_timer = self.create_timer(0.001, self._start_ticking)
        else:
            self._timer = self.create_timer(period_ns * 1e-9, self._locked(self._on_timer))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._locked(self._apply_parameters))

        self._qos = qos
        self._setup_recording(v["record_path"])
        force_unit = "N" if self._area > 0 else "N m^-2"
        log.info(
            f"muscle ready: mode {self._mode}, activation {self._act_input}, spindle "
            f"{'on' if self._spindle else 'off'}, dt={self._dt_s} s, tick "
            f"{v['publish_rate_hz']} Hz, params "
            f"{v['params_file'] or 'preset ' + v['preset']}, L={self._initial_length} nm, "
            f"commands {', '.join(cmd_topics)}, force in {force_unit}, "
            f"sim time {'on' if self._use_sim_time() else 'off'}")

    def _make_driver(self, v: dict[str, Any]) -> MuscleDriver:
        """The MuscleDriver the parameters describe (NodeStartupError if they do not)."""
        mode = self._mode
        tendon = None
        if mode == "mtu" and not self._area > 0:
            raise NodeStartupError("mode mtu needs cross_section_area_m2 > 0 (fibre and "
                                   "tendon forces balance in N)")
        try:
            if mode == "mtu" and v["tendon_model"] != "none":
                if v["tendon_model"] not in TENDON_KINDS:
                    raise NodeStartupError(
                        f"parameter tendon_model={v['tendon_model']!r} must be one of "
                        f"{', '.join(TENDON_KINDS)}, none")
                fmax = float(v["tendon_max_isometric_force_N"]) \
                    or ISOMETRIC_STRESS_N_PER_M2 * self._area
                k = float(v["tendon_stiffness_N_per_m"])
                tendon = TendonParams(
                    kind=v["tendon_model"], slack_length_m=float(v["tendon_slack_length_m"]),
                    max_isometric_force_N=fmax,
                    strain_at_max_isometric_force=float(
                        v["tendon_strain_at_max_isometric_force"]),
                    stiffness_N_per_m=k if k > 0 else None)
            spindle_params = self._spindle_params(v) if self._spindle else None
            cfg = DriverConfig(
                mode=mode, activation=self._act_input, hs_params=self._params,
                initial_hs_length_nm=self._initial_length, tendon=tendon,
                n_half_sarcomeres_in_series=float(v["n_half_sarcomeres_in_series"]),
                cross_section_area_m2=self._area if self._area > 0 else 1.0,
                k_on_per_M_per_s=float(v["calcium_k_on_per_M_per_s"]),
                k_off_per_s=float(v["calcium_k_off_per_s"]), spindle=self._spindle,
                spindle_params=spindle_params,
                spindle_settle_s=float(v["spindle_settle_s"]) if self._spindle else 0.0,
                backend=resolve_backend("auto"))
            return MuscleDriver(cfg)
        except (ParameterError, ModelInputError) as exc:
            raise NodeStartupError(f"model: {exc}") from None

    def _spindle_params(self, v: dict[str, Any]) -> SpindleParams:
        path = v["spindle_params_file"]
        if not path:
            return SpindleParams().replace(
                **{f: float(v["spindle_" + f]) for f in _SPINDLE_GAINS})
        try:
            import yaml
            with open(path, encoding="utf-8") as fp:
                data = yaml.safe_load(fp)
        except (OSError, yaml.YAMLError) as exc:
            raise NodeStartupError(f"spindle_params_file {path}: {exc}") from None
        if not isinstance(data, dict):
            raise NodeStartupError(f"spindle_params_file {path}: not a mapping of "
                                   f"SpindleParams fields")
        return SpindleParams.from_dict(data)

    def _command_specs(self, v: dict[str, Any]) -> list[CommandSpec]:
        """The accepted commands of the mode (topic, driver name, unit, range, initial)."""
        if self._act_input == "direct":
            specs = [CommandSpec("activation", "activation", "", 0.0, 1.0,
                                 initial=self._initial_activation)]
        else:
            specs = [CommandSpec("calcium", "calcium_M", "mol/L", 0.0, 1.0,
                                 initial=float(v["initial_calcium_M"]))]
        if self._mode == "length":
            specs.append(CommandSpec("length_cmd", "length_cmd_nm", "nm",
                                     float(v["length_cmd_min_nm"]),
                                     float(v["length_cmd_max_nm"]),
                                     initial=self._initial_length))
        elif self._mode == "mtu":
            lo, hi = float(v["mtu_length_cmd_min_m"]), float(v["mtu_length_cmd_max_m"])
            if not lo < hi:
                raise NodeStartupError(f"mtu_length_cmd_min_m={lo} must be < "
                                       f"mtu_length_cmd_max_m={hi}")
            specs.append(CommandSpec("mtu_length_cmd", "mtu_length_m", "m", lo, hi,
                                     lo_open=True,
                                     initial=self._driver.rest_mtu_length_m))
        else:
            specs.append(CommandSpec("force_cmd", "force_cmd",
                                     "N" if self._area > 0 else "N m^-2", 0.0, math.inf))
        if self._spindle:
            specs += [CommandSpec("gamma_dynamic", "gamma_dynamic", "", 0.0, 1.0),
                      CommandSpec("gamma_static", "gamma_static", "", 0.0, 1.0)]
        return specs

    def _load_model_params(self, preset_name: str, params_file: str) -> HalfSarcomereParams:
        try:
            if params_file:
                return HalfSarcomereParams.from_yaml(params_file)
            return preset(preset_name)
        except ParameterError as exc:
            raise NodeStartupError(str(exc)) from None

    def _use_sim_time(self) -> bool:
        return bool(self.get_parameter("use_sim_time").value)

    # ------------------------------------------------------ MCAP recording
    def _setup_recording(self, record_path: str) -> None:
        """The ``~/record`` service, and a recording from start-up if ``record_path`` is set."""
        self._mcap_recorder: McapRecorder | None = None
        self._record_flush_timer = None
        self.create_service(SetBool, "~/record", self._locked(self._on_record))
        if record_path:
            try:
                self._open_recording(record_path)
            except RecordingError as exc:
                raise NodeStartupError(f"record_path: {exc}") from None

    def _record_target(self, path: str) -> Path:
        """The file to record to: ``path`` (or a free numbered variant of it), else
        ``<cwd>/<node>_<UTC time>.mcap``."""
        if not path:
            stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
            return free_path(Path.cwd() / f"{self.get_name()}_{stamp}.mcap")
        target = Path(path).expanduser().absolute()
        free = free_path(target)
        if free != target:
            self.get_logger().warning(f"record_path {target} exists; recording to {free}")
        return free

    def _open_recording(self, path: str) -> McapRecorder:
        """Start recording to ``path`` (see :meth:`_record_target`); returns the recorder.

        Raises RecordingError if the file cannot be created.
        """
        target = self._record_target(path)
        sub_names = {s.topic_name for s in self.subscriptions}
        commands = {}
        for short in self._cmd.topics:
            name = self.resolve_topic_name(short)
            if name not in sub_names:  # pragma: no cover - the subscriptions are created above
                raise RecordingError(f"no subscription {name!r} to record")
            commands[short] = name
        outputs = {key: pub.topic_name for key, (pub, _msg) in self._pubs.items()}
        applied = self.resolve_topic_name("~/applied")
        meta = run_metadata(
            package_version=__version__, params_json=self._params.to_json(),
            dt_s=self._dt_s, backend=self.model.backend,
            initial_length_nm=self._initial_length,
            initial_activation=self._initial_activation,
            cross_section_area_m2=self._area, node_name=self.get_fully_qualified_name(),
            use_sim_time=self._use_sim_time(), applied_topic=applied,
            command_topics=commands, output_topics=outputs,
            model_state=(self._hs if self._hs is not None else self._driver).get_state(),
            steps_since_reset=self._steps_since_reset,
            started_clock_ns=self._clock.now().nanoseconds,
            driver_config=self._config.to_dict(),
            state_kind="half_sarcomere" if self._hs is not None else "driver")
        log = self.get_logger()
        rec = McapRecorder(target, meta, command_topics=commands, output_topics=outputs,
                           applied_topic=applied, area_m2=lambda: self._area,
                           qos=self._qos, resolve=self.resolve_topic_name,
                           on_error=log.error)
        self._mcap_recorder = rec
        self.add_recorder(rec)
        # writes only happen on ticks and commands; flush also while the clock stands still
        self._record_flush_timer = self.create_timer(
            0.25, self._locked(rec.maybe_flush), clock=Clock(clock_type=ClockType.STEADY_TIME))
        log.info(f"recording to {rec.path}")
        return rec

    def _stop_recording(self) -> McapRecorder | None:
        """Stop and close the current recording (None if there was none)."""
        rec = self._mcap_recorder
        if rec is None:
            return None
        self._mcap_recorder = None
        if self._record_flush_timer is not None:
            self.destroy_timer(self._record_flush_timer)
            self._record_flush_timer = None
        if rec in self._recorders:
            self.remove_recorder(rec)
        rec.close()
        return rec

    def _on_record(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        """``~/record``: true starts recording (to ``record_path``, or a timestamped file in
        the working directory), false stops; the message says where."""
        rec = self._mcap_recorder
        if rec is not None and (rec.closed or rec.failed):  # stopped by a write error
            self._stop_recording()
            rec = None
        if request.data:
            if rec is not None:
                response.success, response.message = True, f"already recording to {rec.path}"
                return response
            try:
                rec = self._open_recording(self.get_parameter("record_path").value)
            except RecordingError as exc:
                response.success, response.message = False, f"cannot record: {exc}"
                self.get_logger().error(response.message)
                return response
            response.success, response.message = True, f"recording to {rec.path}"
        else:
            if rec is None:
                response.success, response.message = True, "not recording"
                return response
            self._stop_recording()
            response.success = True
            response.message = f"stopped; wrote {rec.message_count} messages to {rec.path}"
            self.get_logger().info(response.message)
        return response

    # -------------------------------------------------------------- recording
    def add_recorder(self, recorder: MuscleRecorder) -> None:
        """Attach a recorder (see :class:`MuscleRecorder`); it is closed by :meth:`close`."""
        with self._lock:
            self._recorders.append(recorder)

    def remove_recorder(self, recorder: MuscleRecorder) -> None:
        """Detach a recorder without closing it."""
        with self._lock:
            self._recorders.remove(recorder)

    def _on_tick_applied(self, record: TickRecord) -> None:
        """Hook: a tick applied ``record`` (called, while recorders are attached, before
        the outputs are published)."""
        for r in self._recorders:
            r.on_tick_applied(record)

    # --------------------------------------------------------------- commands
    def _command(self, topic: str, value: float) -> None:
        if not self._recorders:
            self._hold(topic, value)
            return
        # while recording, store and record under the lock together, so that no tick
        # runs between them: the command log stays in cause-and-effect order with the
        # tick records (a tick that used a command is logged after it)
        with self._lock:
            ok, reason = self._hold(topic, value)
            t_ns = self._clock.now().nanoseconds
            for r in self._recorders:
                r.on_command(t_ns, topic, float(value), ok, reason)

    def _hold(self, topic: str, value: float) -> tuple[bool, str]:
        """Validate and hold one command; (accepted, reason if rejected)."""
        try:
            self._cmd.set(topic, value)
            ok, reason = True, ""
        except CommandRejected as exc:
            ok, reason = False, str(exc)
            spec = self._cmd.spec(topic)
            held = self._cmd.values[spec.name]
            unit = f" {spec.unit}" if spec.unit else ""
            self._warn_cmd[topic].report(
                f"rejected {topic} command: {reason}; keeping the last good value "
                f"({topic} {held!r}{unit}; {self._cmd.rejected_total} rejected so far)")
        return ok, reason

    def _command_callback(self, topic: str):
        # Without the lock unless recording: holding a value is one dict store (the tick
        # copies the dict, both atomic under the GIL), and a command flood must not take
        # the lock from the tick thread message by message.
        def cb(msg: Float64) -> None:
            self._command(topic, msg.data)
        return cb

    # ------------------------------------------------------------------- tick
    def _locked(self, fn: Any) -> Any:
        """``fn`` wrapped to run with the node's lock held."""
        lock = self._lock

        @functools.wraps(fn)  # keeps fn's signature: rclpy passes a TimerInfo only if asked
        def call(*args: Any) -> Any:
            with lock:
                return fn(*args)
        return call

    def _start_ticking(self) -> None:
        """One-shot timer callback: start the tick thread once the node is spun."""
        if self._start_timer is not None:
            self.destroy_timer(self._start_timer)
            self._start_timer = None
            if not self._closed:
                self._timer.start()

    def _on_tick_error(self, exc: BaseException) -> None:
        """The tick thread raised: log it; :func:`main` then ends the process with it."""
        self.tick_error = exc
        self.get_logger().error("tick failed, ticking stopped: " + "".join(
            traceback.format_exception(exc)).rstrip())

    def _on_timer(self) -> None:
        t_mono = time.perf_counter_ns()
        if self._last_tick_mono is not None:
            self._tick_intervals_ns.append(t_mono - self._last_tick_mono)
        self._last_tick_mono = t_mono
        # the commands first, then the clock: a command stored after this snapshot is
        # for the next tick, whose clock reading is later than its arrival
        cmds = self._cmd.snapshot()
        now_ns = self._now_ns()
        plan = self._sched.plan(now_ns)
        if plan.jumped_back:
            self._warn_clock.report(
                f"clock went backwards (now {now_ns} ns); re-anchored the step schedule "
                f"({self._sched.clock_jumps_back} time(s) so far)")
        if plan.skipped:
            self._warn_skip.report(
                f"tick at {now_ns} ns was {plan.n_steps + plan.skipped} steps behind; ran "
                f"max_catchup_steps={plan.n_steps}, skipped {plan.skipped} "
                f"({self._sched.skipped_total} skipped in total; model time now lags the "
                f"clock by {self._sched.skipped_total * self._dt_s:.6g} s)")
        if plan.n_steps == 0:
            return
        first = self._steps_since_reset
        dt = self._dt_s
        done, values = 0, ()
        try:
            if self._hs is not None:  # plain length mode: the half-sarcomere itself
                step, f_act, length = self._hs.step, cmds["activation"], cmds["length_cmd_nm"]
                for _ in range(plan.n_steps):
                    r = step(dt, f_act, length)
                    done += 1
                if done:  # BASE_OUTPUTS, in order (what published_outputs gives here)
                    force = r.force * self._area if self._area > 0 else r.force
                    values = (force, r.f_bound, r.slack, r.hs_length)
            else:
                step = self._driver.step
                result = step(dt, cmds)  # the tick's commands; the driver holds them after
                done = 1
                bad = 0 if result.get("converged", True) else 1
                for _ in range(plan.n_steps - 1):
                    result = step(dt)
                    done += 1
                    if not result.get("converged", True):
                        bad += 1
                if bad:  # force balance (mtu) or force match (force mode) not reached
                    self.unconverged_steps += bad
                    self._warn_model.report(
                        f"{bad} step(s) of this tick did not converge to solver tolerance "
                        f"(residual {result.get('residual_N', math.nan):.3g} N on the last; "
                        f"{self.unconverged_steps} in total)")
                out = published_outputs(result, self._mode, self._area, self._spindle)
                values = tuple(out[key] for key in self._pub_keys)
        except ModelInputError as exc:  # defensive: commands are validated on arrival
            self._warn_model.report(f"model step refused: {exc}")
        self.ticks += 1
        if done == 0:
            return
        self.max_steps_per_tick = max(self.max_steps_per_tick, done)
        self._steps_since_reset = first + done
        if self._recorders:
            self._on_tick_applied(TickRecord(first, done, cmds.get("activation", math.nan),
                                             cmds.get("length_cmd_nm", math.nan),
                                             self._pending_reset, now_ns, cmds))
        self._pending_reset = 0
        self._publish(now_ns, values)
        self._tick_work_ns.append(time.perf_counter_ns() - t_mono)

    def _publish(self, now_ns: int, values: Sequence[Any]) -> None:
        """Publish one tick's outputs, ``values`` in the order of the output topics."""
        for (pub, msg), value in zip(self._pub_list, values):
            # a topic nobody subscribes to (yet) costs only the count (about a third of
            # an unmatched publish); DDS would deliver the message to no one anyway
            if pub.get_subscription_count():
                msg.data = value
                pub.publish(msg)
        if self._recorders:
            out = dict(zip(self._pub_keys, values))
            for rec in self._recorders:
                rec.on_outputs(now_ns, out)

    # ------------------------------------------------------------------ reset
    def reset_muscle(self) -> int:
        """Back to the initial state: model at rest (spindle settled again), initial
        commands, schedule re-anchored.

        Returns the node clock time (ns) of the reset, read after the reset work. Under
        sim time the schedule is re-anchored at that time (0 before the first ``/clock``:
        then the next tick anchors); on the wall clock the next tick anchors it (half a
        step before that tick, see StepScheduler), so that the ticks keep their place
        midway between step boundaries.
        """
        with self._lock:
            if self._hs is not None:
                self._hs.reset()
            else:
                self._driver.reset()
            self._steps_since_reset = 0
            self._cmd.reset()
            now_ns = self._clock.now().nanoseconds
            self._sched.reset(now_ns if self._use_sim_time() else None)
            self._pending_reset = 1
            return now_ns

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        now_ns = self.reset_muscle()
        response.success = True
        held = ", ".join(f"{k} {v!r}" for k, v in self._cmd.values.items())
        response.message = (f"reset at {now_ns} ns: L={self._initial_length} nm, "
                            f"commands {held}, no heads bound")
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------- parameters
    def _validate_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        new = {p.name: p.value for p in params}
        if "use_sim_time" in new and bool(new["use_sim_time"]) != self._use_sim_time():
            return SetParametersResult(
                successful=False,
                reason="use_sim_time cannot change while the model runs (it would switch the "
                       "clock the step schedule is anchored to); restart the node")
        if "cross_section_area_m2" in new and self._mode != "length" \
                and float(new["cross_section_area_m2"]) != self._area:
            return SetParametersResult(
                successful=False,
                reason=f"cross_section_area_m2 is fixed in mode {self._mode} (the fibre "
                       f"force and the force_cmd unit depend on it); restart the node")
        lo = float(new.get("length_cmd_min_nm", self.get_parameter("length_cmd_min_nm").value))
        hi = float(new.get("length_cmd_max_nm", self.get_parameter("length_cmd_max_nm").value))
        if not lo < hi:
            return SetParametersResult(
                successful=False,
                reason=f"length_cmd_min_nm={lo} must be < length_cmd_max_nm={hi}")
        if not lo <= self._initial_length <= hi:
            return SetParametersResult(
                successful=False,
                reason=f"the range [{lo}, {hi}] nm would exclude initial_length_nm="
                       f"{self._initial_length} (the command restored by ~/reset)")
        if "publish_rate_hz" in new and not (
                math.isfinite(new["publish_rate_hz"]) and new["publish_rate_hz"] > 0):
            return SetParametersResult(successful=False, reason="publish_rate_hz must be > 0")
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: Sequence[Parameter]) -> None:
        for p in params:
            if p.name == "publish_rate_hz":
                self._timer.timer_period_ns = int(round(1e9 / float(p.value)))
                self._tick_intervals_ns.clear()  # the statistics are per period
                self._last_tick_mono = None
            elif p.name == "cross_section_area_m2":
                self._area = float(p.value)
            elif p.name == "max_catchup_steps":
                self._sched.set_max_catchup_steps(int(p.value))
        names = {p.name for p in params}
        if names & {"length_cmd_min_nm", "length_cmd_max_nm"} and self._mode == "length":
            self._cmd.set_range("length_cmd", self.get_parameter("length_cmd_min_nm").value,
                                self.get_parameter("length_cmd_max_nm").value)

    # ------------------------------------------------------------ statistics
    @property
    def skipped_steps(self) -> int:
        """Steps dropped by the catch-up bound since start."""
        return self._sched.skipped_total

    @property
    def rejected_commands(self) -> int:
        """Command messages rejected since start."""
        return self._cmd.rejected_total

    @property
    def held_command(self) -> dict[str, float]:
        """Driver command name -> value that the next tick will use."""
        return self._cmd.snapshot()

    @property
    def lock(self) -> threading.RLock:
        """The lock every tick holds: hold it to read :attr:`model` or :attr:`driver`
        between ticks from another thread. With the tick thread, ticks go on until
        :meth:`close` or ``destroy_node`` (also when the executor stops spinning the
        node), so in-process users read the model under this lock."""
        return self._lock

    @property
    def model(self) -> HalfSarcomere:
        """The fibre's half-sarcomere model (read it between ticks only: under
        :attr:`lock`)."""
        return self._hs if self._hs is not None else self._driver.model

    @property
    def driver(self) -> MuscleDriver | None:
        """The MuscleDriver the node steps (read it between ticks only: under :attr:`lock`);
        None in the plain
        length mode (length, direct, no spindle), which steps :attr:`model` directly."""
        return self._driver

    @property
    def config(self) -> DriverConfig:
        """The driver configuration the parameters describe (also in the plain mode)."""
        return self._config

    @property
    def mode(self) -> tuple[str, str, bool]:
        """(mode, activation_input, spindle_enabled)."""
        return self._mode, self._act_input, self._spindle

    def summary(self) -> str:
        """One line of run statistics: counts, and over the last ticks kept (since the
        last ``publish_rate_hz`` change) tick interval, tick jitter (|interval -
        period|) and tick work, us. Safe to call while the node ticks."""
        def pct(data: list[int], q: float) -> str:
            if not data:
                return "nan"
            s = sorted(data)
            return f"{s[min(len(s) - 1, int(q * len(s)))] / 1e3:.1f}"
        # copies first (one C call each): the tick thread may append meanwhile
        iv, work = list(self._tick_intervals_ns), list(self._tick_work_ns)
        med = f"{statistics.median(iv) / 1e3:.1f}" if iv else "nan"
        period = self._timer.timer_period_ns
        jitter = [abs(x - period) for x in iv]
        return (f"summary: ticks={self.ticks} steps={self._sched.steps_total} "
                f"skipped_steps={self._sched.skipped_total} "
                f"max_steps_per_tick={self.max_steps_per_tick} "
                f"clock_jumps_back={self._sched.clock_jumps_back} "
                f"rejected_commands={self._cmd.rejected_total} "
                f"tick_interval_us_median={med} tick_interval_us_p99={pct(iv, 0.99)} "
                f"tick_interval_us_max={max(iv) / 1e3 if iv else math.nan:.1f} "
                f"tick_jitter_us_median={pct(jitter, 0.5)} "
                f"tick_jitter_us_p99={pct(jitter, 0.99)} "
                f"tick_work_us_median={pct(work, 0.5)} "
                f"tick_work_us_p99={pct(work, 0.99)}")

    def destroy_node(self) -> None:
        """Stop the tick thread (it publishes), then destroy the node's entities."""
        timer = getattr(self, "_timer", None)
        if isinstance(timer, WallTicker):
            timer.cancel(timeout_s=CLOSE_TIMEOUT_S)
        super().destroy_node()

    def close(self) -> None:
        """SHUTDOWN HOOK: stop ticking, close the recorders, log the summary (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if isinstance(self._timer, WallTicker):
            # joined outside the lock it takes; bounded, so that a tick stuck in the
            # middleware cannot keep the recordings from being closed
            if not self._timer.cancel(timeout_s=CLOSE_TIMEOUT_S):
                print(f"[muscle_node] the tick thread did not stop within "
                      f"{CLOSE_TIMEOUT_S:g} s; closing the recordings anyway",
                      file=sys.stderr, flush=True)
        else:
            self._timer.cancel()
        locked = self._lock.acquire(timeout=CLOSE_TIMEOUT_S)
        try:
            for r in self._recorders:
                try:
                    r.close()
                except Exception as exc:  # a failing recorder must not block shutdown
                    print(f"[muscle_node] closing a recorder failed: {exc!r}",
                          file=sys.stderr)
        finally:
            if locked:
                self._lock.release()
        print(f"[muscle_node] {self.get_fully_qualified_name()} {self.summary()}",
              file=sys.stderr, flush=True)


#: Longest time the spin loop blocks without checking its stop conditions, s (steady
#: clock, so that a node under sim time with a stopped /clock is still woken). A stop
#: signal wakes the loop at once (node_process); a tick error is seen within this time.
#: Long, because every wake-up of the executor holds the interpreter lock for a while,
#: which the tick thread then waits for (10 wake-ups/s doubled the tick jitter p99).
STOP_POLL_S = 1.0
#: Longest wait of :meth:`MuscleNode.close` for the tick thread and for the lock, s.
CLOSE_TIMEOUT_S = 2.0
#: The muscle_node process's GIL switch interval, s (Python's default is 0.005).
SWITCH_INTERVAL_S = 0.0001


def make_executor(kind: str = "single_threaded") -> Any:
    """The executor of the ``muscle_node`` process (``MuscleNode.executor_kind``, from the
    parameter ``executor``).

    ``single_threaded``: a SingleThreadedExecutor (under sim time, and on request); its
    Python wait-set handling costs about 0.15 ms per wake-up (an empty 1 kHz rclpy timer
    alone takes about 35 % of a core here). ``events`` (the default on the wall clock):
    rclpy's experimental EventsExecutor, which waits and takes messages in C++; wall
    clock only.
    """
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``muscle_node``: spin until SIGINT/SIGTERM; 0 on a clean exit.

    The process's own handlers (installed before rclpy initialises, so a signal
    during start-up is not lost) only set a flag; the signal also wakes the executor,
    so the spin loop sees it at once, then closes the node (recorder hook), destroys it and shuts
    rclpy down. A second signal while stopping exits at once. The shell is
    :func:`xbridge_ros.node_process.run_node`.
    """
    def executor_for(node: MuscleNode) -> Any:
        # A steady-clock timer wakes the executor every STOP_POLL_S even when a sim-time
        # node's /clock has stopped, so the stop flag is still seen.
        node.create_timer(STOP_POLL_S, lambda: None,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        return make_executor(node.executor_kind)

    def after_spin(node: MuscleNode) -> None:
        if node.tick_error is not None:  # a bug in a tick: end the process with it
            raise node.tick_error

    # the tick thread needs the GIL within its tick while the executor thread handles a
    # command flood: switch threads every 0.1 ms instead of Python's default 5 ms (at
    # 20 000 commands/s: 0.83-0.94 kHz of ticks, against 0.38-0.79 kHz with 0.5 or 5 ms)
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    return run_node("muscle_node", lambda: MuscleNode(destroy_on_error=False),
                    (NodeStartupError,), args=args,
                    keep_spinning=lambda node: node.tick_error is None,
                    after_spin=after_spin,
                    ros_node=lambda node: node, make_executor=executor_for,
                    destroy=lambda node: node.destroy_node(), poll_s=STOP_POLL_S,
                    on_exit=lambda node: node.close(),
                    stopped_during_startup="stopped during start-up")


if __name__ == "__main__":
    sys.exit(main())
