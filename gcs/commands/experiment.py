"""``gcs experiment <name>``: reproductions of the paper's figures.

Each experiment is a module ``gcs/experiments/<name>.py`` exposing
``add_parser(subparsers)``, which registers ``<name>`` with
``set_defaults(func=run)``; listing its name in :data:`EXPERIMENTS` is all it
takes to add one.
"""

from __future__ import annotations

import argparse

#: experiment modules under gcs.experiments, in the order ``--help`` lists them
EXPERIMENTS = ("coverage", "convergence", "trajectory")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``experiment`` and one sub-subcommand per experiment module."""
    p = subparsers.add_parser("experiment", help="reproduce the paper's figures (Fig. 3, 4, 5)",
                              description="Reproduce the paper's figures; each writes CSV + PNG to --out DIR.")
    sub = p.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    sub.required = True
    from ..cli import register
    register(sub, "gcs.experiments", EXPERIMENTS)
    return p
