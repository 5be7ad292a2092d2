"""The ``xbridge`` command: offline simulation, experiments, replay and the demo.

Each subcommand lives in a module exposing ``add_parser(subparsers)`` (which
registers the subcommand and sets ``func``) so this file only lists them.
Errors the user can fix print one line to stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__

SUBCOMMAND_MODULES = (
    "xbridge_ros.cli_simulate",
    "xbridge_ros.cli_experiment",
    "xbridge_ros.cli_replay",
    "xbridge_ros.cli_demo",
    "xbridge_ros.cli_fit",
)


class UserError(Exception):
    """An error to report as one line, without a traceback."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="xbridge", description="Cross-bridge half-sarcomere model tools.")
    parser.add_argument("--version", action="version", version=f"xbridge {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``xbridge``; returns the exit status."""
    from .core.model import ModelInputError
    from .core.params import ParameterError
    from .core.protocol_io import ProtocolError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, ParameterError, ProtocolError, ModelInputError) as exc:
        print(f"xbridge {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"xbridge {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`, which has exited
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
