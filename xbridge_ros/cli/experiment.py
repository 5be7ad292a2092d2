"""``xbridge experiment NAME|all --out DIR [--quick]``: the thesis's experiments and figures,
plus the extension experiments ``workloop`` and ``spindle``."""

from __future__ import annotations

import argparse
import sys
import time

from ..core.protocols import list_protocols

#: Experiments with their own runner (not a protocol run): name -> one-line description.
EXTENSION_EXPERIMENTS = {
    "workloop": "muscle-tendon work loops: a stimulus-phase sweep of net work per cycle "
                "(xbridge_ros.experiments.workloop.run_workloop_sweep; workloop.csv, "
                "workloop.json, workloop.png)",
    "spindle": "muscle spindle Ia/II responses: rest-history and stretch-velocity protocols "
               "(xbridge_ros.experiments.spindle.run_spindle_experiment; spindle_*.csv, "
               "spindle_summary.json, spindle.png)",
    "hopping": "a MuJoCo hopper in closed loop with the cross-bridge and the Hill muscle: "
               "hop height, frequency, peak force, net work per hop, a floor step down "
               "(xbridge_ros.body.hopping_experiment; hopping_summary.json, hopping.png, "
               "hopping_perturbation.png)",
}


def add_parser(sub) -> None:
    """Register the ``experiment`` subcommand."""
    ext = "; ".join(f"'{k}': {v}" for k, v in EXTENSION_EXPERIMENTS.items())
    p = sub.add_parser(
        "experiment", help="run the thesis's (and the extension) experiments: CSV, JSON, "
                           "figures",
        description="Run an experiment protocol of config/protocols (or a protocol .yaml "
                    "file), or 'all' (the six thesis experiments: force_length, "
                    "force_velocity, ramp_hold_velocity, ramp_hold_length, small_steps, "
                    "history; 'all' does not include the extension experiments). Every "
                    "variant of a protocol runs as one batch. Writes NAME.csv (one row per "
                    "variant), NAME_traces.csv (time series), NAME.png (the figure) and "
                    "summary.json (updated, for single experiments) into --out. Units: nm, "
                    "s, N m^-2; velocities in L0/s, positive = shortening. Extension "
                    f"experiments, run by name only, with their own files (summary.json is "
                    f"not touched): {ext}. The half-sarcomere work-loop protocol itself "
                    "runs as a protocol by its path, config/protocols/workloop.yaml.")
    names = ["all", *EXTENSION_EXPERIMENTS,
             *(n for n in list_protocols()
               if n not in EXTENSION_EXPERIMENTS and n not in PLAYER_ONLY_PROTOCOLS)]
    p.add_argument("name", metavar="NAME|all",
                   help=f"one of: {', '.join(names)}, or a path to a protocol .yaml")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--quick", action="store_true",
                   help="reduced size (the protocols' quick forms: fewer variants, "
                        "shorter holds; fewer phases or rest values for the extension "
                        "experiments), as the tests use")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--sweep", action="append", metavar="PARAM=VALUES", default=None,
                   help="sweep a model parameter over values (V1,V2,... or linspace(a,b,n) "
                        "or geomspace(a,b,n)); repeat for a grid; writes NAME_sweep.json/.csv "
                        "(xbridge_ros.fitting.sweep)")
    p.add_argument("--dask", metavar="N", type=int, default=None,
                   help="run the sweep's points on a Dask LocalCluster of N worker processes")
    p.add_argument("--scheduler", metavar="ADDR", default=None,
                   help="run the sweep's points on the Dask cluster of this scheduler")
    p.set_defaults(func=run)


#: Protocols whose lengths are not half-sarcomere lengths: for protocol_player only.
PLAYER_ONLY_PROTOCOLS = {
    "workloop_mtu": "holds muscle-tendon lengths for protocol_player (see "
                    "docs/extensions.md); run the tendon work loop as 'xbridge experiment "
                    "workloop'",
}


def _run_extension(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    if args.name == "workloop":
        from ..experiments.workloop import run_workloop_sweep

        res = run_workloop_sweep(args.out, quick=args.quick)
        for ph, w, pw in zip(res["phases"], res["net_work_J"], res["mean_power_W"]):
            print(f"stim phase {ph:.3f}: net work {w * 1e6:+.3f} uJ/cycle, "
                  f"mean power {pw * 1e6:+.3f} uW")
        files = res["files"]
    elif args.name == "hopping":
        from ..body.hopping_experiment import print_summary, run_hopping_experiment

        res = run_hopping_experiment(args.out, quick=args.quick)
        print_summary(res)
        files = res["files"]
    else:
        from ..experiments.spindle import run_spindle_experiment

        run_spindle_experiment(args.out, quick=args.quick)
        files = ["spindle_summary.json and the spindle CSV and PNG files"]
    print(f"wrote {', '.join(str(f) for f in files)} "
          f"(total {time.perf_counter() - t0:.1f} s)")
    return 0


def run(args: argparse.Namespace) -> int:
    """Execute ``xbridge experiment``."""
    if args.sweep or args.dask or args.scheduler:
        from ..fitting.sweep import run_sweep_cli

        return run_sweep_cli(args)
    if args.name in EXTENSION_EXPERIMENTS:
        return _run_extension(args)
    if args.name in PLAYER_ONLY_PROTOCOLS:
        from .errors import UserError

        raise UserError(f"{args.name!r} {PLAYER_ONLY_PROTOCOLS[args.name]}")
    from ..experiments.thesis import EXPERIMENTS, run_all

    names = EXPERIMENTS if args.name == "all" else (args.name,)
    t0 = time.perf_counter()
    summary = run_all(args.out, names, quick=args.quick, progress=not args.no_progress,
                      stream=sys.stderr)
    for key, value in summary.items():
        if key != "_meta":
            print(f"{key}: {value['variants']} variant(s) in {value['wall_s']:.1f} s")
    print(f"wrote {args.out}/summary.json and the CSV and PNG files "
          f"(total {time.perf_counter() - t0:.1f} s)")
    return 0
