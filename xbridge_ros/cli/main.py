"""The ``xbridge`` command: offline simulation, experiments, replay and the demo.

Each subcommand lives in a module of this package exposing ``add_parser(subparsers)``
(which registers the subcommand and sets ``func``; heavy imports wait for ``func``), so
this file only lists them. Errors the user can fix (:class:`~.errors.UserError` and the
model's, protocols' and recordings' own) print one line to stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import sys

from .. import __version__
from . import benchmark, demo, experiment, fit, recover, replay, simulate
from .errors import UserError

#: The subcommand modules, in help order.
SUBCOMMANDS = (simulate, experiment, replay, recover, demo, fit, benchmark)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="xbridge", description="Cross-bridge half-sarcomere model tools.")
    parser.add_argument("--version", action="version", version=f"xbridge {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in SUBCOMMANDS:
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``xbridge``; returns the exit status."""
    from ..core.model import ModelInputError
    from ..core.params import ParameterError
    from ..core.protocol_io import ProtocolError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, ParameterError, ProtocolError, ModelInputError) as exc:
        print(f"xbridge {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except UnicodeDecodeError as exc:  # a text input file that is not UTF-8. A safety net:
        # the YAML inputs (core.yaml_files), protocol CSVs and fit targets' time-series CSVs
        # name the file themselves; an input read elsewhere still gets one line here
        print(f"xbridge {args.command}: error: an input file is not UTF-8 text: {exc}",
              file=sys.stderr)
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
