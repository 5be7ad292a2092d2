"""``xbridge simulate PROTOCOL.csv -o OUT.csv [--preset NAME | --params FILE.yaml]``."""

from __future__ import annotations

import argparse

from ..core.params import HalfSarcomereParams, preset, preset_names
from ..core.protocol_io import read_protocol_csv, write_result_csv
from ..core.simulate import simulate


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
    p.add_argument("protocol", metavar="PROTOCOL.csv")
    p.add_argument("-o", "--output", required=True, metavar="OUT.csv")
    add_common_model_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``xbridge simulate``."""
    params = params_from_args(args)
    proto = read_protocol_csv(args.protocol)
    result = simulate(params, proto.dt_s, proto.f_act, proto.cmd_length)
    write_result_csv(args.output, proto.t, result)
    print(f"wrote {len(proto.t)} rows (dt = {proto.dt_s:g} s) to {args.output}")
    return 0
