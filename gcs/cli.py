"""Command line: ``gcs <subcommand>``; it only wires the pipeline's stages together.

Each subcommand lives in its own ``gcs/commands/<name>.py`` module exposing
``add_parser(subparsers)``, which registers the parser and sets ``func``.  A
:class:`~gcs.errors.GcsError` is printed on one line (``gcs: error: ...``) and
the process exits with its ``exit_code``; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import Sequence

from .errors import GcsError

#: subcommand modules under gcs.commands, in the order ``--help`` lists them
COMMANDS = ("site", "scenario", "plan", "experiment", "review", "upload", "download", "fly", "abort")


def register(sub, package: str, names) -> None:
    """Import ``package.<name>`` for each name and let it add its parser to ``sub``."""
    for name in names:
        importlib.import_module(f"{package}.{name}").add_parser(sub)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gcs", description="Mission generator for UAV swarms: site -> grid -> HPs -> route -> missions.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    register(sub, "gcs.commands", COMMANDS)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gcs`` console script; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except GcsError as exc:
        if args.debug:
            raise
        print(f"gcs: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("gcs: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:             # e.g. `gcs plan ... | head`: the reader went away, not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
