"""``xbridge recover RUN``: make a recording cut short (SIGKILL, full disk) readable by every
tool (see :mod:`xbridge_ros.recording.recover`)."""

from __future__ import annotations

import argparse

from .errors import UserError


def add_parser(sub) -> None:
    """Register the ``recover`` subcommand."""
    p = sub.add_parser(
        "recover", help="repair a recording cut short (killed writer, full disk)",
        description="Rewrite RUN (a .mcap file or a rosbag2 bag directory) up to its last "
                    "complete chunk with summary, footer and (for a bag directory) "
                    "metadata.yaml, so that rosbags, ros2 bag and Foxglove open it; in a "
                    "muscle_node recording up to its last whole tick, so that xbridge "
                    "replay --verify accepts it. Complete files are left as they are; a "
                    "file a recorder is still writing, a stub without a complete message "
                    "and a damaged (not cut) file are refused. Streams: one chunk in "
                    "memory at a time.")
    p.add_argument("run", metavar="RUN", help=".mcap file or bag directory")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``xbridge recover``."""
    from ..recording import RecordingError
    from ..recording.recover import recover_recording

    try:
        report = recover_recording(args.run)
    except RecordingError as exc:
        raise UserError(str(exc)) from None
    print(report.summary())
    return 0
