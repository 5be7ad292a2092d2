"""``xbridge simulate PROTOCOL.csv|BAG -o OUT.csv [--preset NAME | --params FILE.yaml]``.

The input is a protocol CSV, or a recording of commands (a ``.mcap`` file or a rosbag2
directory, e.g. recorded elsewhere with ``ros2 bag record``): its activation and length
channels are held at the model's step (``--dt``) the way muscle_node holds commands, and
the model runs over them without ROS (see :func:`protocol_from_bag`).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from ..core.params import HalfSarcomereParams, preset, preset_names
from ..core.protocol_io import read_protocol, write_result
from ..core.simulate import simulate
from .errors import UserError


def add_common_model_args(parser: argparse.ArgumentParser) -> None:
    """--preset / --params, shared by the subcommands that build a model."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--preset", default="thesis", choices=preset_names(),
                       help="named parameter set (default: thesis)")
    group.add_argument("--params", metavar="FILE.yaml",
                       help="YAML parameter file (may name a preset to start from)")


def params_from_args(args: argparse.Namespace) -> HalfSarcomereParams:
    """The parameter set chosen by --preset or --params."""
    if getattr(args, "params", None):
        return HalfSarcomereParams.from_yaml(args.params)
    return preset(args.preset)


def add_parser(sub) -> None:
    """Register the ``simulate`` subcommand."""
    p = sub.add_parser(
        "simulate", help="run the model over a protocol CSV",
        description="Run one half-sarcomere over PROTOCOL.csv (columns t,f_act,cmd_length in "
                    "s, fraction, nm at a uniform step = the model's dt). The model starts at "
                    "rest at the first row's cmd_length; output row k is the state after the "
                    "step of input row k (t, cmd_length, hs_length, f_bound, force, "
                    "force_active, force_passive, f_overlap, f_act, slack as 0/1; forces in "
                    "N m^-2, lengths in nm).")
    p.add_argument("protocol", metavar="PROTOCOL.csv|BAG",
                   help="protocol CSV (or .parquet, with pyarrow), or a .mcap file / "
                        "rosbag2 directory of commands")
    p.add_argument("-o", "--output", required=True, metavar="OUT.csv",
                   help="output CSV (or .parquet, with pyarrow: much faster to write)")
    p.add_argument("--dt", type=float, default=None, metavar="S",
                   help="bags only: model time step, s (default 0.001, muscle_node's dt_s)")
    p.add_argument("--activation-channel", default="", metavar="TOPIC",
                   help="bags only: channel of the activation (default: the one ending in "
                        "/activation)")
    p.add_argument("--length-channel", default="", metavar="TOPIC",
                   help="bags only: channel of the length command, nm (default: the one "
                        "ending in /length_cmd)")
    add_common_model_args(p)
    p.set_defaults(func=run)


def is_bag(path: str | Path) -> bool:
    """True for a rosbag2 directory or an ``.mcap`` file (else: a protocol CSV)."""
    p = Path(path)
    return p.is_dir() or p.suffix == ".mcap"


def protocol_from_bag(path: str | Path, dt_s: float, *, activation_channel: str = "",
                      length_channel: str = "") -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The per-step commands of a recording: ``(f_act, cmd_length_nm, notes)``.

    Times count from the first command (t = 0). Step k (from k dt to (k + 1) dt) uses the
    last message at or before ``k dt + dt / 2`` on each channel: what muscle_node, whose
    step boundaries lie midway between its ticks, holds for that step; so a protocol
    played by protocol_player (row k at k dt) and recorded comes back row for row. Before
    the first activation message the activation is 0; the model starts at rest at the
    first length command. Commands muscle_node would reject (non-finite, activation
    outside [0, 1], length <= 0) are dropped and counted in a note. The run lasts until
    the recording's last log time on any channel.

    Raises:
        UserError: unreadable recording, missing channels, no length command, bad dt.
    """
    from ..ros.protocol_player import PlayerError, schedule_from_mcap

    if not (dt_s is not None and math.isfinite(dt_s) and dt_s > 0):
        raise UserError(f"--dt {dt_s!r} must be a time step > 0 s")
    try:
        s = schedule_from_mcap(path, activation_channel=activation_channel,
                               length_cmd_channel=length_channel)
    except PlayerError as exc:
        raise UserError(str(exc)) from None
    notes = list(s.notes)
    n_steps = int(math.floor(s.duration_s / dt_s + 1e-9)) + 1
    if n_steps > 50_000_000:
        raise UserError(f"{path}: {s.duration_s:g} s at dt {dt_s:g} s is {n_steps} steps "
                        f"(over 50 million); use a larger --dt")
    query = np.arange(n_steps) * dt_s + dt_s / 2
    held = {}
    for topic, ok, start in (("activation", lambda v: 0.0 <= v <= 1.0, 0.0),
                             ("length_cmd", lambda v: v > 0, None)):
        ts = np.array([m.t_s for m in s.messages if m.topic == topic])
        vs = np.array([m.value for m in s.messages if m.topic == topic])
        good = np.array([math.isfinite(v) and ok(v) for v in vs], dtype=bool)
        if (~good).any():
            notes.append(f"dropped {int((~good).sum())} invalid {topic} command(s) of "
                         f"{s.channels[topic]!r}, as muscle_node would")
        ts, vs = ts[good], vs[good]
        if topic == "length_cmd" and not len(vs):
            raise UserError(f"{path}: no valid length command on {s.channels[topic]!r}")
        idx = np.searchsorted(ts, query, side="right") - 1
        first = start if start is not None else vs[0]
        held[topic] = np.where(idx >= 0, vs[np.maximum(idx, 0)], first)
    return held["activation"], held["length_cmd"], notes


def run(args: argparse.Namespace) -> int:
    """Execute ``xbridge simulate``."""
    params = params_from_args(args)
    if is_bag(args.protocol):
        dt = 0.001 if args.dt is None else float(args.dt)
        fa, cmd, notes = protocol_from_bag(args.protocol, dt,
                                           activation_channel=args.activation_channel,
                                           length_channel=args.length_channel)
        for note in notes:
            print(f"xbridge simulate: {note}", file=sys.stderr)
        result = simulate(params, dt, fa, cmd)
        write_result(args.output, result["t"], result)
        print(f"wrote {len(fa)} rows (dt = {dt:g} s, commands of {args.protocol}) to "
              f"{args.output}")
        return 0
    if args.dt is not None or args.activation_channel or args.length_channel:
        raise UserError("--dt, --activation-channel and --length-channel are for bags; a "
                        "protocol CSV has its own step")
    proto = read_protocol(args.protocol)
    result = simulate(params, proto.dt_s, proto.f_act, proto.cmd_length)
    write_result(args.output, proto.t, result)
    print(f"wrote {len(proto.t)} rows (dt = {proto.dt_s:g} s) to {args.output}")
    return 0
