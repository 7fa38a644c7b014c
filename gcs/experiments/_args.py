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
