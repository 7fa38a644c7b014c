"""Argument checks shared by the experiments."""

from __future__ import annotations

import argparse

from ..config import TrajectoryConfig
from ..errors import ConfigError


def check_seeds(args: argparse.Namespace) -> int:
    """``--seeds S`` (at least 1)."""
    if args.seeds < 1:
        raise ConfigError(f"--seeds {args.seeds}: give at least 1 seed")
    return int(args.seeds)


def trajectory_config(args: argparse.Namespace) -> TrajectoryConfig:
    """The paper's TrajectoryConfig, with ``--episodes E`` (at least 1) when given."""
    if getattr(args, "episodes", None) is None:
        return TrajectoryConfig()
    if args.episodes < 1:
        raise ConfigError(f"--episodes {args.episodes}: give at least 1 episode")
    return TrajectoryConfig(episodes=args.episodes)


def add_out_flags(p: argparse.ArgumentParser) -> None:
    """``--out DIR`` and ``--force``, the same rules as ``gcs plan --out`` (docs/output-files.md)."""
    from ..commands._common import add_out_flags as add
    add(p, "an earlier output of the same experiment", "the runs")


def reserve_out(args: argparse.Namespace, name: str, files: tuple[str, ...]):
    """Check and reserve ``--out`` before any run: :class:`gcs.output.OutputDir` (fill ``.tmp``, then commit)."""
    from ..output import holds_only, reserve_dir
    return reserve_dir(args.out, force=getattr(args, "force", False), ours=holds_only(files),
                       what=f"an earlier output of gcs experiment {name}")
