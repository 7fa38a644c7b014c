"""Command line: ``gcs <subcommand>``; it only wires the pipeline's stages together.

Each subcommand lives in its own ``gcs/commands/<name>.py`` module exposing
``add_parser(subparsers)``, which registers the parser and sets ``func``.  Only
the module of the command being run is imported (``gcs --help`` imports none),
so starting is fast.  Every failure becomes one line on stderr and the exit
code of docs/exit-codes.md: 2 bad input, 1 runtime failure, 130 interrupted;
``--debug`` adds the traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
import traceback
from typing import Sequence

from . import __version__
from .errors import GcsError
from .interrupts import RECEIVED, interrupted_message, on_sigint, unraisable_hook, was_interrupted

#: subcommand → its one-line help (what ``gcs --help`` lists, in this order); tests/test_cli.py checks that
#: each module registers the same text
COMMANDS = {
    "site": "validate a site GeoJSON and print a summary",
    "scenario": "write a synthetic site GeoJSON (the paper's scenario)",
    "plan": "plan the swarm's missions for a site and write them",
    "experiment": "reproduce the paper's figures (Fig. 3, 4, 5)",
    "review": "check a plan directory and write its HTML report",
    "upload": "upload a plan to its vehicles, read it back and verify it",
    "download": "read a vehicle's mission into a .waypoints file",
    "fly": "fly an uploaded plan: check, wait until ready, arm, start, follow until landed",
    "abort": "stop a flight: hold (default), land or rtl, every vehicle at once",
}

EXIT_OK, EXIT_RUNTIME, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class Parser(argparse.ArgumentParser):
    """argparse, with a usage error on one line (``gcs plan: error: ... (see gcs plan --help)``), exit 2."""

    def error(self, message: str):
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def register(sub, package: str, names) -> None:
    """Import ``package.<name>`` for each name and let it add its parser to ``sub``."""
    for name in names:
        importlib.import_module(f"{package}.{name}").add_parser(sub)
    for p in sub.choices.values():
        _add_debug(p)


def _add_debug(p: argparse.ArgumentParser) -> None:
    """``--debug`` is accepted after the subcommand too."""
    if "--debug" not in p._option_string_actions:
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser; with ``argv``, only the module of the command ``argv`` names is imported."""
    parser = Parser(prog="gcs", description="Mission generator for UAV swarms: site -> grid -> HPs -> route -> "
                                            "missions. Exit codes: 0 done, 1 runtime failure, 2 bad input, "
                                            "130 interrupted (docs/exit-codes.md).")
    parser.add_argument("--version", action="version", version=f"gcs {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    wanted = None if argv is None else next((a for a in argv if not a.startswith("-")), None)
    if wanted in COMMANDS:
        for name in COMMANDS:
            if name == wanted:
                register(sub, "gcs.commands", [name])
            else:
                sub.add_parser(name, help=COMMANDS[name], add_help=False)
    elif argv is None:
        register(sub, "gcs.commands", COMMANDS)
    else:
        for name, text in COMMANDS.items():
            sub.add_parser(name, help=text, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gcs`` console script; returns the exit code (never raises, but SystemExit of --help)."""
    previous = signal.signal(signal.SIGINT, on_sigint) if _main_thread() else None
    previous_hook, sys.unraisablehook = sys.unraisablehook, unraisable_hook
    RECEIVED.clear()
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    try:
        args = build_parser(argv).parse_args(argv)
        code = int(args.func(args) or 0)
        if was_interrupted():           # a library swallowed the KeyboardInterrupt: still say what happened
            return _interrupted(previous, debug)
        return code
    except KeyboardInterrupt:
        return _interrupted(previous, debug)
    except Exception as exc:
        if was_interrupted(exc):        # e.g. an ImportError "initialization failed" caused by Ctrl-C
            return _interrupted(previous, debug)
        return _error(exc, debug)
    finally:
        sys.unraisablehook = previous_hook
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _interrupted(previous, debug: bool) -> int:
    if previous is not None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)   # a second Ctrl-C must not interrupt the message
    return _fail(interrupted_message(), EXIT_INTERRUPTED, debug)


def _error(exc: Exception, debug: bool) -> int:
    """One line and the exit code of docs/exit-codes.md for every error."""
    if isinstance(exc, GcsError):
        return _fail(f"gcs: error: {exc}", exc.exit_code, debug)
    if isinstance(exc, BrokenPipeError):    # `gcs plan ... | head`: the reader went away, not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_RUNTIME
    if isinstance(exc, MemoryError):
        return _fail("gcs: error: out of memory; try a coarser grid (--cell) or a smaller site", EXIT_RUNTIME, debug)
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        return _fail(f"gcs: error: {where}{exc.strerror or exc}", EXIT_RUNTIME, debug)
    return _fail(f"gcs: internal error: {type(exc).__name__}: {exc} (a bug; rerun with --debug for the "
                 "traceback and report it)", EXIT_RUNTIME, debug)


def _fail(line: str, code: int, debug: bool) -> int:
    if debug:
        traceback.print_exc()
    with contextlib.suppress(BrokenPipeError, ValueError):
        sys.stdout.flush()
    print(" ".join(line.split("\n")), file=sys.stderr, flush=True)
    return code


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
