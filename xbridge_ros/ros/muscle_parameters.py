"""muscle_node's parameters: the one table of name, type (the default's), default, range,
description with units and read-only flag (see :class:`xbridge_ros.ros.parameters.ParameterSpec`).

docs/muscle_node.md describes them; :func:`xbridge_ros.runtime.muscle_config.build_loop`
turns their values into the muscle loop. No rclpy import.
"""

from __future__ import annotations

from ..core.driver import ACTIVATIONS, MODES
from ..core.params import preset_names
from ..core.spindle import SpindleParams
from ..runtime.muscle_config import SPINDLE_GAIN_FIELDS
from .parameters import ParameterSpec, table

#: Values of the ``executor`` parameter.
EXECUTORS = ("auto", "single_threaded", "events")
#: Values of the ``tick_source`` parameter.
TICK_SOURCES = ("auto", "thread", "timer")

#: Spindle gains exposed as parameters ``spindle_<field>``: SpindleParams field ->
#: (description, range). Defaults are SpindleParams' (docs/spindle.md gives the sources).
_SPINDLE_GAINS = {
    'baseline_activation_bag': (
        'activation of the bag fiber without gamma drive, fraction',
        (0.0, 1.0)),
    'baseline_activation_chain': (
        'activation of the chain fiber without gamma drive, fraction',
        (0.0, 1.0)),
    'k_dynamic_bag_spikes_per_s_per_N_per_m2': (
        'Ia dynamic gain on bag force, spikes/s per N m^-2',
        (0.0, 1.0)),
    'k_yank_bag_spikes_per_s_per_N_per_m2_per_s': (
        'Ia gain on positive bag yank, spikes/s per N m^-2 s^-1',
        (0.0, 1.0)),
    'k_static_chain_spikes_per_s_per_N_per_m2': (
        'Ia static gain on chain force, spikes/s per N m^-2',
        (0.0, 1.0)),
    'ii_k_chain_spikes_per_s_per_N_per_m2': (
        'II gain on chain force, spikes/s per N m^-2',
        (0.0, 1.0)),
    'ia_threshold_spikes_per_s': (
        'Ia recruitment threshold, spikes/s',
        (0.0, 1000.0)),
    'ii_threshold_spikes_per_s': (
        'II recruitment threshold, spikes/s',
        (0.0, 1000.0)),
}
assert tuple(_SPINDLE_GAINS) == SPINDLE_GAIN_FIELDS

#: name -> spec of every muscle_node parameter.
MUSCLE_PARAMETERS: dict[str, ParameterSpec] = table([
    ParameterSpec(
        'muscles', [],
        'names of the muscles this node runs, all on one clock and one dt_s (a limb in one '
        'node); empty = one muscle with the topics at the node\'s namespace (as before '
        'muscles existed). Each muscle takes the per-muscle parameters as <name>.<parameter> '
        '(e.g. biceps.mode, biceps.cross_section_area_m2), defaulting to the node-level '
        'values, and has its topics under <name>/',
        constraints='distinct names, each a valid ROS name token'),
    ParameterSpec(
        'per_muscle_topics', True,
        'with muscles: also the std_msgs topics of each muscle under its name (commands and '
        'outputs); false = only the set topics (muscle_states, muscle_activity, the array '
        'and stamped commands), far fewer DDS entities for hundreds of muscles'),
    ParameterSpec(
        'dt_s', 0.0,
        'model time step, s; each tick runs floor(clock elapsed / dt) - steps done so far; '
        '0 = the smallest recommended_dt_s of the muscles\' parameter sets (a fast preset '
        'asks for 0.1 ms: ten steps per 1 kHz tick), else 0.001',
        range=(0.0, 0.1), constraints='0 (auto) or >= 1e-6'),
    ParameterSpec(
        'publish_rate_hz', 1000.0,
        'timer (tick) rate on the node clock, Hz; every tick that ran steps publishes once; may '
        'change at runtime',
        range=(0.1, 50000.0),
        read_only=False),
    ParameterSpec(
        'preset', 'thesis',
        'model parameter preset, used when params_file is empty',
        constraints="one of: " + ", ".join(preset_names())),
    ParameterSpec(
        'params_file', '',
        'YAML file of model parameters (HalfSarcomereParams.from_yaml); empty = use preset',
        constraints='path or empty'),
    ParameterSpec(
        'initial_length_nm', 1160.0,
        'half-sarcomere length and length command at start and after ~/reset, nm',
        range=(1.0, 10000.0),
        constraints='within [length_cmd_min_nm, length_cmd_max_nm]'),
    ParameterSpec(
        'initial_activation', 0.0,
        'activation held at start and after ~/reset, fraction',
        range=(0.0, 1.0)),
    ParameterSpec(
        'cross_section_area_m2', 0.0,
        'fibre cross-section area, m^2: > 0 = the per-muscle force topic is stress * area, N; '
        '0 = that topic is the stress, N m^-2 (muscle_states effort is in N either way: '
        'stress * 1e-4 m^2 for a muscle without an area); may change at runtime (one muscle, '
        'length mode)',
        range=(0.0, 1.0),
        read_only=False),
    ParameterSpec(
        'qos_depth', 10,
        'history depth (KEEP_LAST) of the output topics, messages',
        range=(1, 10000)),
    ParameterSpec(
        'qos_command_depth', 1000,
        'history depth (KEEP_LAST) of the command subscriptions, messages: the default '
        'holds the commands of a 1 kHz stream over the longest tick stall the node '
        'catches up (max_catchup_steps = 1000 steps of 1 ms); messages lost beyond it are '
        'counted (lost_commands)',
        range=(1, 100000)),
    ParameterSpec(
        'qos_reliability', 'reliable',
        'reliability of all command and output topics',
        constraints='reliable | best_effort'),
    ParameterSpec(
        'qos_command_reliability', 'reliable',
        'reliability of the command subscriptions: reliable (default; a best-effort '
        'publisher that appears gets a best-effort twin subscription, so every publisher '
        'reaches the node) or best_effort (one subscription; reliable publishers then '
        'deliver best-effort)',
        constraints='reliable | best_effort'),
    ParameterSpec(
        'timed_command_interpolation', 'hold',
        'stamped commands (muscle_commands): hold = each step uses the latest sample '
        'stamped at or before its time; linear = the straight line between the samples '
        'before and after it', constraints='hold | linear'),
    ParameterSpec(
        'timed_command_max_lead_s', 60.0,
        'the most a muscle_commands stamp may lie ahead of the model time, s; later '
        'stamps are rejected', range=(0.0, 3600.0)),
    ParameterSpec(
        'max_catchup_steps', 1000,
        'the most model steps one tick may run; steps due beyond it are skipped, counted and '
        'warned about; may change at runtime',
        range=(1, 10000000),
        read_only=False),
    ParameterSpec(
        'length_cmd_min_nm', 500.0,
        'smallest accepted length command, nm; may change at runtime',
        range=(1.0, 10000.0),
        read_only=False,
        constraints='< length_cmd_max_nm'),
    ParameterSpec(
        'length_cmd_max_nm', 2500.0,
        'largest accepted length command, nm; may change at runtime',
        range=(1.0, 10000.0),
        read_only=False,
        constraints='> length_cmd_min_nm'),
    ParameterSpec(
        'record_path', '',
        'MCAP recording (*.mcap file, else a rosbag2 directory) made from start-up; empty = record'
        ' only on ~/record (then to <cwd>/<node>_<UTC time>.mcap)',
        constraints='path or empty'),
    ParameterSpec(
        'executor', 'auto',
        'rclpy executor of the muscle_node process: single_threaded (SingleThreadedExecutor), '
        "events (rclpy's experimental EventsExecutor: waits and takes messages in C++ at a "
        'fraction of the CPU; under use_sim_time its timers follow /clock, tested in the hopper '
        'lockstep) or auto (events on the wall clock, single_threaded under use_sim_time)',
        constraints=" | ".join(EXECUTORS)),
    ParameterSpec(
        'tick_source', 'auto',
        "what drives the ticks: thread (a thread of the node's own sleeping to each wall-clock "
        'deadline: the least CPU), timer (an rclpy timer on the node clock) or auto (thread on the'
        ' wall clock, timer under use_sim_time); thread is refused under use_sim_time',
        constraints=" | ".join(TICK_SOURCES)),
    ParameterSpec(
        'step_mode', 'tick',
        'what runs the model steps: tick (ticks at publish_rate_hz on the node clock) or '
        'cosim (no ticks: each stamped request on cosim/request runs the steps up to its '
        'stamp and is answered on cosim/reply; docs/cosim.md); cosim refuses use_sim_time',
        constraints="tick | cosim"),
    ParameterSpec(
        'tick_thread_priority', 0,
        'real-time scheduling of the tick thread (tick_source thread): 1..99 = SCHED_FIFO at '
        "that priority, as ros2_control's controller manager does (Linux; needs CAP_SYS_NICE "
        'or an rtprio limit; refused: one warning, normal scheduling); 0 = normal',
        range=(0, 99)),
    ParameterSpec(
        'sim_time_anchor_s', 0.0,
        'under use_sim_time: the /clock time, s, at which the step schedule is anchored from '
        'the start, so that the first /clock reading after it already runs the steps since then '
        '(a lockstep simulator sets it to the time of its anchor; body_node: anchor_time_s, then '
        'a lost or coalesced first /clock cannot shift the schedule); 0 = anchor at the first '
        '/clock reading. Ignored on the wall clock',
        range=(0.0, 1e9)),
    ParameterSpec(
        'mode', 'length',
        'what the length-side command is: length = half-sarcomere length (length_cmd, nm); mtu = '
        'muscle-tendon length (mtu_length_cmd, m) through a series tendon; force = force '
        '(force_cmd, unit of force) with the length following',
        constraints=" | ".join(MODES)),
    ParameterSpec(
        'activation_input', 'direct',
        'direct = activation topic (fraction); calcium = calcium topic (mol/L) through '
        'thin-filament on/off kinetics',
        constraints=" | ".join(ACTIVATIONS)),
    ParameterSpec(
        'initial_calcium_M', 0.0,
        'calcium held at start and after ~/reset, mol/L (calcium input)',
        range=(0.0, 1.0)),
    ParameterSpec(
        'calcium_k_on_per_M_per_s', 1000000.0,
        'calcium on-rate of the activation kinetics, M^-1 s^-1',
        range=(0.001, 1000000000000.0),
        constraints='> 0'),
    ParameterSpec(
        'calcium_k_off_per_s', 20.0,
        'calcium off-rate of the activation kinetics, s^-1',
        range=(0.0, 1000000.0)),
    ParameterSpec(
        'n_half_sarcomeres_in_series', 1.0,
        'half-sarcomeres in series in the fibre (fibre length = n * hs_length); mtu mode',
        range=(1.0, 1000000000.0)),
    ParameterSpec(
        'tendon_model', 'degroote2016',
        'series tendon of mtu mode: linear, degroote2016 (exponential force-strain curve) or none '
        '(rigid: the MTU length maps onto the fibre)',
        constraints='linear | degroote2016 | none'),
    ParameterSpec(
        'tendon_slack_length_m', 0.001,
        'tendon slack length, m (mtu mode)',
        range=(1e-09, 10.0),
        constraints='> 0'),
    ParameterSpec(
        'tendon_stiffness_N_per_m', 0.0,
        'linear tendon stiffness, N m^-1; 0 = tendon_max_isometric_force_N / (strain at it * slack'
        ' length)',
        range=(0.0, 1000000000000.0)),
    ParameterSpec(
        'tendon_max_isometric_force_N', 0.0,
        'force at which the tendon strain is tendon_strain_at_max_isometric_force, N; 0 = the '
        "fibre's, 1.62e5 N m^-2 * cross_section_area_m2",
        range=(0.0, 1000000000.0)),
    ParameterSpec(
        'tendon_strain_at_max_isometric_force', 0.049,
        "tendon strain at the max isometric force (0.049: OpenSim's default)",
        range=(0.0001, 1.0),
        constraints='> 0'),
    ParameterSpec(
        'mtu_length_cmd_min_m', 0.0,
        'accepted mtu_length_cmd must be > this, m',
        range=(0.0, 100.0),
        constraints='< mtu_length_cmd_max_m'),
    ParameterSpec(
        'mtu_length_cmd_max_m', 1.0,
        'largest accepted mtu_length_cmd, m',
        range=(1e-09, 100.0),
        constraints='> mtu_length_cmd_min_m'),
    ParameterSpec(
        'spindle_enabled', False,
        'add a muscle spindle (gamma_dynamic, gamma_static in; spindle/ia_rate, spindle/ii_rate '
        'out)'),
    ParameterSpec(
        'spindle_settle_s', 3.0,
        'isometric settling of the spindle at start and on ~/reset, s (loads its resting '
        'cross-bridges; costs ~0.12 s of CPU per s)',
        range=(0.0, 60.0)),
    ParameterSpec(
        'spindle_params_file', '',
        'YAML/JSON file of SpindleParams fields; empty = defaults with the spindle_* gains below '
        '(a file overrides them)',
        constraints='path or empty'),
] + [
    ParameterSpec("spindle_" + f, float(SpindleParams.__dataclass_fields__[f].default),
                  desc + " (spindle_enabled, no spindle_params_file)", range=rng)
    for f, (desc, rng) in _SPINDLE_GAINS.items()
])

#: The parameters that each muscle of ``muscles`` takes as ``<name>.<parameter>``
#: (read-only; default: the node-level value). The others are the node's.
PER_MUSCLE = tuple(n for n in MUSCLE_PARAMETERS if n not in (
    "muscles", "per_muscle_topics", "dt_s", "publish_rate_hz", "qos_depth",
    "qos_command_depth", "qos_reliability",
    "qos_command_reliability", "timed_command_interpolation", "timed_command_max_lead_s",
    "max_catchup_steps", "record_path", "executor", "tick_source", "tick_thread_priority",
    "sim_time_anchor_s", "step_mode"))


def muscle_parameter_specs(name: str, node_values: dict) -> list[ParameterSpec]:
    """The per-muscle parameters of muscle ``name``: ``name.<p>`` for every :data:`PER_MUSCLE`
    parameter, defaulting to the node-level value ``node_values[p]``."""
    out = []
    for p in PER_MUSCLE:
        s = MUSCLE_PARAMETERS[p]
        out.append(ParameterSpec(f"{name}.{p}", node_values[p],
                                 f"muscle {name}: {s.description}", s.range, True,
                                 s.constraints))
    return out


def blame_muscle(message: str, v: dict, per_muscle: dict[str, dict], *,
                 sim_time: bool) -> str:
    """A start-up error of a node with several muscles, naming the muscle it comes from.

    ``message`` is the one-line MuscleConfigError of building every muscle; if it names no
    muscle, the first muscle whose own ``<name>.<parameter>`` values differ from the
    node-level ones and that fails alone with the same message is named
    (``muscle a: unknown preset 'nope' (parameter a.preset)``); otherwise (a node-level
    value) the message is returned as it is.
    """
    from ..runtime.muscle_config import MuscleConfigError, build_loop

    if any(f"muscle {name}" in message for name in per_muscle):
        return message
    for name, mv in per_muscle.items():
        own = [p for p in PER_MUSCLE if mv.get(p) != v.get(p)]
        if not own:
            continue
        try:
            build_loop(v, sim_time=sim_time, muscles={name: mv})
        except MuscleConfigError as exc:
            if str(exc) == message:
                params = ", ".join(f"{name}.{p}" for p in own)
                return f"muscle {name}: {message} (its own parameter(s): {params})"
    return message
