"""Offline re-simulation of a muscle_node recording, and verification against it (no ROS).

:func:`load_run` reads a recording made by :mod:`xbridge_ros.recording.recorder` and checks it;
:func:`resimulate` runs the model over its applied channel; :func:`verify` compares the
re-simulated outputs with the recorded ones; :func:`write_csv` / :func:`write_mcap` save the
result. ``xbridge replay`` (:mod:`xbridge_ros.cli.replay`) is the command-line front end.

One concern per module, every public name importable from here: :mod:`.load` (the
recording's metadata, channels and applied records), :mod:`.resimulate` (the muscle
loop over them), :mod:`.compare` (the deviations from the recorded outputs),
:mod:`.states` (the recorded ``muscle_states`` / ``muscle_activity`` as series to compare),
:mod:`.verdict` (what the deviations mean on this platform), :mod:`.output` (CSV, MCAP).

Re-simulation: a :class:`~xbridge_ros.core.driver.MuscleDriver` built from the recorded
driver configuration (metadata ``driver_config_json``: mode, activation path, tendon, spindle,
backend; a recording of the first format version, without it, is a length-mode run of the
recorded parameter set) starts from the recorded start state (the rest state, or the state
when ``~/record`` started mid-run). For every applied record (tick) the driver is reset if
``reset_flag`` is 1, then runs ``n_steps`` steps of ``dt_s`` with the record's commands (the
applied fields of the mode's commands); the outputs of the tick's last step, as the node
publishes them (:func:`~xbridge_ros.recording.recorder.published_outputs`), are the tick's
outputs. In length mode with direct activation and no spindle the driver is bit-identical
to a bare :class:`~xbridge_ros.core.model.HalfSarcomere`, and the replay uses that instead
(fast path, below): a model with the recorded parameter
set, initial length and backend starts from the recorded start state (the rest state, or the
state when ``~/record`` started mid-run). For every applied record (tick) the model is reset if
``reset_flag`` is 1, then runs ``n_steps`` steps of ``dt_s`` with the record's ``f_act`` and
``cmd_length_nm``; the outputs of the tick's last step are the tick's outputs (``force`` scaled
by the record's ``cross_section_area_m2`` when > 0, as the node publishes it). Consecutive
ticks are expanded into per-step arrays and run in one :meth:`HalfSarcomere.run` call (one
compiled loop with the numba backend), which gives exactly the floats of stepping one at a
time, so a recording reproduces bit for bit on the backend it was made with.

Times are integer ns of the recording's log times (node clock); lengths nm; force N m^-2, or
N where the area is > 0.
"""

from __future__ import annotations

from .compare import (
    VERIFIED_OUTPUTS,
    Deviation,
    format_deviations,
    verify,
)
from .load import (
    RecordedMuscle,
    ReplayError,
    RunInfo,
    applied_array,
    driver_command_names,
    load_run,
    run_info,
)
from .output import (
    CSV_COLUMNS,
    CSV_EXTRA_OUTPUTS,
    output_path_kind,
    write_csv,
    write_mcap,
)
from .resimulate import (
    ReplayResult,
    make_loop,
    replay_file,
    resimulate,
)

__all__ = [
    "CSV_COLUMNS",
    "CSV_EXTRA_OUTPUTS",
    "Deviation",
    "RecordedMuscle",
    "ReplayError",
    "ReplayResult",
    "RunInfo",
    "VERIFIED_OUTPUTS",
    "applied_array",
    "driver_command_names",
    "format_deviations",
    "load_run",
    "make_loop",
    "output_path_kind",
    "replay_file",
    "resimulate",
    "run_info",
    "verify",
    "write_csv",
    "write_mcap",
]
