"""``xbridge fit SPEC.yaml --out DIR [--seed N] [--scheduler ADDR | --local-cluster N]``:
fit model parameters to data (see docs/fitting.md)."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub) -> None:
    """Register the ``fit`` subcommand."""
    p = sub.add_parser(
        "fit", help="fit model parameters to curves, time series or recordings",
        description="Fit the parameters a YAML fit spec names (bounds, optional log "
                    "scaling) to its targets (force-length and steady-state force-velocity "
                    "points, e.g. the DeGroote-Fregly 2016 curves; CSV time series; MCAP "
                    "recordings of muscle_node): a global stage (differential evolution, "
                    "each generation run as batches) then a local one (least_squares, "
                    "robust loss, Jacobian uncertainty). Writes NAME_params.yaml (for "
                    "--params and muscle_node's params_file), NAME_report.json and "
                    "NAME_fit.png into --out. Deterministic for a given --seed, in process "
                    "or on Dask. See docs/fitting.md.")
    p.add_argument("spec", metavar="SPEC.yaml", help="the fit spec")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the global stage (default: the spec's seed)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDR", default=None,
                       help="evaluate the batches on the Dask cluster of this scheduler "
                            "(e.g. tcp://scheduler-host:8786)")
    where.add_argument("--local-cluster", metavar="N", type=int, default=None,
                       help="evaluate the batches on a Dask LocalCluster of N worker "
                            "processes on this machine")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.add_argument("--allow-truncated", action="store_true",
                   help="accept recording targets cut short (no MCAP footer: the recorder "
                        "was killed), using their complete chunks (or run xbridge recover "
                        "on them first)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``xbridge fit``."""
    from ..fitting import FitError, load_spec
    from ..fitting.objective import Objective
    from ..fitting.report import ProgressPrinter
    from ..fitting.run import fit, main_command
    from .errors import UserError

    try:
        spec = load_spec(args.spec, allow_truncated=args.allow_truncated)
        if args.seed is not None and args.seed < 0:
            raise FitError(f"--seed {args.seed} must be >= 0")
        progress = ProgressPrinter(sys.stderr, enabled=not args.no_progress)
        evaluator = None
        if args.scheduler or args.local_cluster is not None:
            from ..fitting.distributed import DaskEvaluator

            if args.local_cluster is not None and args.local_cluster < 1:
                raise FitError(f"--local-cluster {args.local_cluster} must be >= 1")
            evaluator = DaskEvaluator(Objective(spec), scheduler=args.scheduler,
                                      n_workers=args.local_cluster or 2)
        try:
            report = fit(spec, args.out, seed=args.seed, evaluator=evaluator,
                         progress=progress, command=main_command())
        finally:
            if evaluator is not None:
                evaluator.close()
    except FitError as exc:
        raise UserError(str(exc)) from None
    for name, p in report["parameters"].items():
        print(f"{name} = {p['value']:.6g} +- {p['sd']:.3g}"
              f"{'  (at a bound)' if p['at_bound'] else ''}")
    state = "converged" if report["converged"] else "NOT CONVERGED: " + report["message"]
    print(f"cost {report['cost']:.6g}, {state}, {report['wall_s']:.1f} s")
    print(f"wrote {', '.join(report['files'].values())}")
    return 0
