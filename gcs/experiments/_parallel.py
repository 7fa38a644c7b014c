"""Run an experiment's independent tasks serially, on local processes or on a Dask cluster.

``--jobs N`` runs them through joblib (N worker processes, loky); ``--dask tcp://HOST:PORT``
sends them to a running Dask scheduler and ``--dask local`` starts a ``LocalCluster`` on the
loopback interface, both through joblib's Dask backend (``pip install 'gcs[dask]'``).  Every
task carries its own seeds (derived from the experiment seed and the task's coordinates,
never from the worker or the order of completion), and results are put back in task order:
the output files are byte-identical to a serial run.  The progress bar shows tasks done and
the estimated time left.
"""

from __future__ import annotations

import argparse
import contextlib
import os
from typing import Any, Callable, Iterator, Sequence

from ..errors import ClusterError, ConfigError
from ..progress import ProgressBar

CONNECT_TIMEOUT_S = 30.0     # how long to wait for a remote Dask scheduler


def add_parallel_args(p: argparse.ArgumentParser) -> None:
    """``--jobs N`` and ``--dask ADDRESS|local`` on an experiment's parser."""
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="run the tasks in N local worker processes (joblib; default 1: serial)")
    p.add_argument("--dask", default=None, metavar="tcp://HOST:PORT|local",
                   help="run the tasks on a Dask cluster (a scheduler's address, or 'local' for a LocalCluster "
                        "on 127.0.0.1 with --jobs workers); needs pip install 'gcs[dask]'")


def _indexed(fn: Callable, i: int, task: Any) -> tuple[int, Any]:
    return i, fn(task)


def run_tasks(fn: Callable[[Any], Any], tasks: Sequence[Any], *, jobs: int = 1, dask: str | None = None,
              bar: ProgressBar | None = None) -> list:
    """``[fn(t) for t in tasks]``, in task order, computed serially, on ``jobs`` processes or on Dask.

    ``fn`` must be a module-level function and the tasks picklable.  ``bar`` (if given) is
    advanced as tasks finish, with the estimated time left."""
    tasks = list(tasks)
    if jobs < 1:
        raise ConfigError(f"--jobs {jobs}: give at least 1 worker")
    if bar is not None:
        bar.update(0, len(tasks))
    out: list = [None] * len(tasks)
    if dask is None and jobs == 1:
        for i, t in enumerate(tasks):
            out[i] = fn(t)
            if bar is not None:
                bar.tick()
        return out
    from joblib import Parallel, delayed, parallel_config

    calls = (delayed(_indexed)(fn, i, t) for i, t in enumerate(tasks))
    with contextlib.ExitStack() as stack:
        if dask is not None:
            stack.enter_context(_dask_client(dask, jobs))
            stack.enter_context(parallel_config(backend="dask"))
            par = Parallel(n_jobs=-1, return_as="generator_unordered")
        else:
            par = Parallel(n_jobs=jobs, return_as="generator_unordered")
        for i, res in par(calls):
            out[i] = res
            if bar is not None:
                bar.tick()
    return out


@contextlib.contextmanager
def _dask_client(address: str, jobs: int) -> Iterator[Any]:
    """A dask.distributed Client on ``address`` (or on a new loopback LocalCluster for ``local``)."""
    if address != "local" and "://" not in address:
        raise ConfigError(f"--dask {address!r}: expected a scheduler address such as tcp://HOST:PORT, or local")
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("--dask needs dask.distributed, which is not installed: pip install 'gcs[dask]'") \
            from None
    with contextlib.ExitStack() as stack:
        try:
            if address == "local":
                workers = jobs if jobs > 1 else max(1, os.cpu_count() or 1)
                cluster = stack.enter_context(LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                    scheduler_port=0, dashboard_address=None))
                client = stack.enter_context(Client(cluster, timeout="60s"))
            else:
                client = stack.enter_context(Client(address, timeout=f"{CONNECT_TIMEOUT_S}s"))
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"--dask {address}: cannot reach the Dask scheduler ({exc}); "
                               "check the address and that dask-scheduler runs there") from None
        yield client
