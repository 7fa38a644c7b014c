"""Experiments scale out: --jobs (joblib) and --dask (LocalCluster on loopback) write what the serial run writes."""

from __future__ import annotations

import pytest

from gcs.cli import main
from gcs.errors import ClusterError, ConfigError
from gcs.experiments import _parallel


def _square(x: int) -> int:
    return x * x


def test_tasks_come_back_in_task_order_whatever_finishes_first():
    tasks = list(range(12))[::-1]
    assert _parallel.run_tasks(_square, tasks, jobs=2) == [t * t for t in tasks]
    assert _parallel.run_tasks(_square, tasks) == [t * t for t in tasks]


def _run(kind, out, *extra):
    args = {"trajectory": ["--seeds", "1", "--hps-sets", "4,6"],
            "convergence": ["--seeds", "2", "--episodes", "2"],
            "coverage": ["--seeds", "2", "--methods", "greedy"]}[kind]
    assert main(["experiment", kind, "--out", str(out), *args, "--quiet", *extra]) == 0
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


@pytest.mark.parametrize("kind", ["trajectory", "convergence", "coverage"])
def test_jobs_2_writes_byte_identical_files(kind, tmp_path):
    serial = _run(kind, tmp_path / "serial")
    assert _run(kind, tmp_path / "jobs", "--jobs", "2") == serial


def test_a_dask_local_cluster_on_loopback_writes_the_serial_csv(tmp_path):
    pytest.importorskip("dask.distributed")
    serial = _run("trajectory", tmp_path / "serial")
    dask = _run("trajectory", tmp_path / "dask", "--dask", "local", "--jobs", "2")
    assert dask["trajectory.csv"] == serial["trajectory.csv"]
    assert dask == serial


def test_a_bad_dask_address_or_job_count_is_one_line_and_writes_nothing(tmp_path, capsys):
    for extra in (["--dask", "nowhere"], ["--jobs", "0"]):
        assert main(["experiment", "convergence", "--out", str(tmp_path / "x"), "--seeds", "1", "--episodes", "1",
                     "--quiet", *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and ("--dask" in err or "--jobs" in err)
    assert not (tmp_path / "x").exists()


def test_an_unreachable_scheduler_is_a_runtime_error(monkeypatch):
    pytest.importorskip("dask.distributed")
    monkeypatch.setattr(_parallel, "CONNECT_TIMEOUT_S", 1.0)
    import socket
    with socket.socket() as s:                 # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ClusterError, match="cannot reach the Dask scheduler"):
        _parallel.run_tasks(_square, [1, 2], dask=f"tcp://127.0.0.1:{port}")
    with pytest.raises(ConfigError, match="at least 1"):
        _parallel.run_tasks(_square, [1], jobs=0)
