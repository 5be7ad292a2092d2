"""``xbridge replay RUN.mcap [-o OUT.mcap|OUT.csv] [--verify]``: re-simulate a recording."""

from __future__ import annotations

import argparse
import time

from ..recording import RecordingError
from .errors import UserError


def add_parser(sub) -> None:
    """Register the ``replay`` subcommand."""
    p = sub.add_parser(
        "replay", help="re-simulate a muscle_node recording offline (and verify it)",
        description="Re-simulate a muscle_node MCAP recording (file or rosbag2 directory) "
                    "from its 'xbridge' metadata (parameters, driver configuration: mode, "
                    "activation input, tendon, spindle; dt, backend, start state) and "
                    "its applied channel (the commands every tick's steps used), as fast as "
                    "the model runs. -o writes the re-simulated outputs per tick: OUT.csv "
                    "(t_ns, applied fields, force in the published unit, stresses in N m^-2, "
                    "bound_fraction, f_overlap, slack 0/1, hs_length_nm, and the mode's "
                    "fibre/tendon lengths in m and spindle rates in spikes/s) or OUT.mcap (a "
                    "recording like the input with the re-simulated outputs). --verify "
                    "compares with the recorded outputs: on the platform that made the "
                    "recording (its stored fingerprint: processor features, Python, numpy, "
                    "numba) every output must be bit-identical; on another platform, or for "
                    "a recording without a fingerprint, within --rtol of each output's "
                    "range. It prints one line saying which, and exits 1 on a deviation "
                    "beyond that. Unreadable or invalid recordings exit 2 with one line.")
    p.add_argument("recording", metavar="RUN.mcap")
    p.add_argument("-o", "--output", metavar="OUT.mcap|OUT.csv")
    p.add_argument("--verify", action="store_true",
                   help="compare with the recorded outputs; exit 1 on any deviation")
    p.add_argument("--rtol", type=_positive_float, default=None, metavar="R",
                   help="with --verify on another platform: the largest deviation allowed, "
                        "relative to each output's range over the run (default 1e-9)")
    p.add_argument("--exact", action="store_true",
                   help="with --verify: require bit-identity on any platform")
    p.add_argument("--allow-truncated", action="store_true",
                   help="replay a recording without MCAP footer (killed writer) up to its "
                        "last complete chunk")
    p.add_argument("--backend", choices=("numpy", "numba"),
                   help="model backend (default: the one recorded; another one agrees only "
                        "to rounding, so --verify then compares within --rtol)")
    p.set_defaults(func=run)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text}")
    return value


def run(args: argparse.Namespace) -> int:
    """Execute ``xbridge replay``."""
    from ..replay import (
        ReplayError,
        format_deviations,
        output_path_kind,
        replay_file,
        verify,
        write_csv,
        write_mcap,
    )
    from ..replay.verdict import DEFAULT_RTOL, judge, platform_match
    try:
        t0 = time.perf_counter()
        rec, info, result = replay_file(args.recording, verify_outputs=args.verify,
                                        allow_truncated=args.allow_truncated,
                                        backend=args.backend)
        wall = time.perf_counter() - t0
        span_s = result.steps * info.dt_s
        note = " (truncated recording)" if rec.truncated else ""
        print(f"replayed {result.n_ticks} ticks, {result.steps} steps ({span_s:.6g} s of model "
              f"time) with the {result.backend} backend in {wall:.3g} s incl. reading "
              f"({span_s / wall:.3g} recorded s per wall s){note}")
        if args.output:
            if output_path_kind(args.output) == "csv":
                write_csv(args.output, result)
            else:
                write_mcap(args.output, rec, info, result)
            print(f"wrote {args.output}")
        if args.verify:
            devs, vnote = verify(rec, info, result)
            match = platform_match(info.metadata, info.backend, result.backend)
            verdict = judge(devs, match, rtol=args.rtol or DEFAULT_RTOL,
                            exact=True if args.exact else None)
            print(f"verify: {'OK' if verdict.ok else 'FAILED'}, {verdict.line}"
                  f"{'; ' + vnote if vnote else ''}")
            for line in format_deviations(devs):
                print(line)
            return 0 if verdict.ok else 1
    except (RecordingError, ReplayError) as exc:
        raise UserError(str(exc)) from None
    return 0
