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
                    "compares with the recorded outputs and exits 1 unless all are "
                    "bit-identical. Unreadable or invalid recordings exit 2 with one line.")
    p.add_argument("recording", metavar="RUN.mcap")
    p.add_argument("-o", "--output", metavar="OUT.mcap|OUT.csv")
    p.add_argument("--verify", action="store_true",
                   help="compare with the recorded outputs; exit 1 on any deviation")
    p.add_argument("--allow-truncated", action="store_true",
                   help="replay a recording without MCAP footer (killed writer) up to its "
                        "last complete chunk")
    p.add_argument("--backend", choices=("numpy", "numba"),
                   help="model backend (default: the one recorded; another one agrees only "
                        "to rounding, about 1e-13 relative, so --verify then fails)")
    p.set_defaults(func=run)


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
            ok = all(d.mismatches == 0 for d in devs)
            print(f"verify: {'OK, bit-identical' if ok else 'FAILED'}"
                  f"{'; ' + vnote if vnote else ''}")
            for line in format_deviations(devs):
                print(line)
            return 0 if ok else 1
    except (RecordingError, ReplayError) as exc:
        raise UserError(str(exc)) from None
    return 0
