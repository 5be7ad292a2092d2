"""``xbridge benchmark [EXPERIMENT ...] --model M [--model M ...] --out DIR [--quick]
[--list]``: every model against published muscle experiments (docs/benchmark/)."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub) -> None:
    """Register the ``benchmark`` subcommand."""
    p = sub.add_parser(
        "benchmark", help="score models against published muscle experiments",
        description="Simulate the cat soleus of the published experiments (Kirsch 1994 "
                    "impedance, Herzog & Leonard 2002 force enhancement, force-velocity, "
                    "force-length, short-range stiffness, Leonard 2010) with each --model "
                    "(a cross-bridge preset or params file, 'hill' for the DeGroote-Fregly "
                    "Hill muscle, 'mujoco' for MuJoCo's muscle) and score it against the "
                    "data. Writes DIR/benchmark_summary.json, DIR/benchmark.md (the "
                    "scoreboard) and figures. Scores are split into fit and validation "
                    "(BENCHMARKS.md). See docs/benchmark/README.md.")
    p.add_argument("experiments", nargs="*", metavar="EXPERIMENT",
                   help="experiments to run (default: all; see --list)")
    p.add_argument("--model", action="append", default=[], metavar="M",
                   help="a preset, a params file (.yaml/.json), hill or mujoco; repeatable")
    p.add_argument("--out", metavar="DIR", help="output directory")
    p.add_argument("--quick", action="store_true",
                   help="a test-sized run (a few cells and trials; seconds)")
    p.add_argument("--list", action="store_true",
                   help="list the experiments and models and exit")
    p.add_argument("--tendon", choices=("rigid", "elastic"), default="rigid",
                   help="the soleus's tendon: rigid (default; one batch per experiment) or "
                        "elastic (the De Groote tendon through core.mtu, slower); MuJoCo's "
                        "muscle is always rigid")
    p.add_argument("--no-figures", action="store_true", help="write no figures")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDR", default=None,
                       help="spread the (experiment, model) pairs over the Dask cluster of "
                            "this scheduler (e.g. tcp://host:8786)")
    where.add_argument("--local-cluster", "--dask", metavar="N", type=int, default=None,
                       dest="local_cluster",
                       help="spread them over a Dask LocalCluster of N worker processes")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``xbridge benchmark``."""
    from ..benchmark import BenchmarkError, list_experiments
    from ..benchmark.models import MODEL_ALIASES, model_names
    from ..benchmark.run import run_benchmark
    from .errors import UserError

    if args.list:
        print("experiments:")
        for name, desc in list_experiments():
            print(f"  {name:24s} {desc}")
        print("models: a cross-bridge params file (.yaml/.json), or")
        for name in model_names():
            print(f"  {name:24s} {MODEL_ALIASES.get(name, 'cross-bridge preset')}")
        return 0
    try:
        if not args.model:
            raise BenchmarkError("give at least one --model (see --list)")
        if not args.out:
            raise BenchmarkError("give --out DIR")
        client, close = None, None
        if args.scheduler or args.local_cluster is not None:
            from ..benchmark.distributed import connect

            client, close = connect(args.scheduler, args.local_cluster or 2)
        try:
            summary = run_benchmark(args.experiments, args.model, args.out,
                                    quick=args.quick,
                                    elastic_tendon=args.tendon == "elastic",
                                    progress=lambda s: print(s, file=sys.stderr),
                                    client=client, figures=not args.no_figures)
        finally:
            if close is not None:
                close()
    except BenchmarkError as exc:
        raise UserError(str(exc)) from None
    from pathlib import Path

    print(f"wrote {', '.join(str(Path(args.out) / f) for f in summary['files'].values())}")
    return 0
