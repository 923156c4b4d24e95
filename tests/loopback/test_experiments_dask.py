"""Experiments on a real Dask cluster: a ``dask scheduler`` and two ``dask worker`` processes on loopback.

A reduced full-stack sweep goes through them while one worker is killed (SIGKILL, like a lost machine)
with a run in flight: the scheduler gives its runs to the other worker, every run is stored once, its files
(trajectories, made on the worker) arrive in the store, and a run's numbers are the ones a local run of the
same spec gives.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from mission.experiments import scale
from mission.experiments.cli import DaskError, run_specs
from mission.experiments.runs import execute, traj_name
from mission.experiments.store import ResultStore

distributed = pytest.importorskip("distributed", reason="the Dask test needs 'distributed' (the dev extra)")

pytestmark = [pytest.mark.loopback, pytest.mark.slow]

DASK = [sys.executable, "-m", "distributed.cli.dask_scheduler"]  # what `dask scheduler` runs
WORKER = [sys.executable, "-m", "distributed.cli.dask_worker"]  # what `dask worker` runs


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """(scheduler address, worker processes): one scheduler, two single-thread workers, all on 127.0.0.1."""
    port = _free_tcp_port()
    address = f"tcp://127.0.0.1:{port}"
    log = (tmp_path / "dask.log").open("wb")
    procs: list[subprocess.Popen[bytes]] = []
    try:
        procs.append(
            subprocess.Popen(
                [*DASK, "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                stdout=log,
                stderr=log,
            )
        )
        workers = [
            subprocess.Popen(
                [
                    *WORKER,
                    address,
                    "--host",
                    "127.0.0.1",
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                    "--memory-limit",
                    "0",
                    "--name",
                    f"w{i}",
                    "--death-timeout",
                    "60",
                ],
                stdout=log,
                stderr=log,
            )
            for i in range(2)
        ]
        procs += workers
        with distributed.Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address, workers
    finally:
        for p in reversed(procs):
            _stop(p)
        log.close()


def test_sweep_on_a_cluster_survives_a_killed_worker(tmp_path: Path, cluster: Any) -> None:
    address, workers = cluster
    specs = scale.specs("sim", [3.0, 4.0], 2)  # 4 runs, ~5 s each
    store = ResultStore(tmp_path / "out", "scale", "sim")
    killed: list[int] = []

    def kill_a_busy_worker(row: dict[str, Any]) -> None:
        if killed:
            return
        with distributed.Client(address, timeout="10s") as client:
            pids = client.run(os.getpid)  # {worker address: its process id}
            busy = [w for w, keys in client.processing().items() if keys]
            assert busy, "a run should still be in flight when the first row arrives"
            pid = int(pids[busy[0]])
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    ok, failed, interrupted = run_specs(
        specs, store, workers=1, desc="scale (sim, dask)", on_row=kill_a_busy_worker, dask=address
    )
    assert killed and killed[0] in {w.pid for w in workers}
    dead = next(w for w in workers if w.pid == killed[0])
    assert dead.wait(timeout=10) == -signal.SIGKILL
    assert (ok, failed, interrupted) == (4, 0, False)
    lines = [json.loads(x) for x in (store.dir / "results.jsonl").read_text().splitlines()]
    assert sorted(r["key"] for r in lines) == sorted(s.key for s in specs)  # each run stored once
    for r in lines:
        assert r["status"] == "ok" and r["winner"] == "intruder", r
        assert "_files" not in r
    recorded = [s for s in specs if s.record_traj]
    assert recorded
    for s in recorded:  # made on a worker, written here
        assert (store.dir / "traj" / f"{traj_name(s.key)}.npz").exists(), s.key
    # the cluster's numbers are a local run's numbers
    local = execute(specs[0], str(tmp_path / "local"))
    remote = {r["key"]: r for r in lines}[specs[0].key]
    for k in ("l_d_over_R", "t_final_s", "sim_ticks", "terminal_event"):
        assert remote[k] == local[k], k


@pytest.mark.extended  # 10 s of the client's connect timeout
def test_unreachable_scheduler_is_a_clear_error(tmp_path: Path) -> None:
    port = _free_tcp_port()
    store = ResultStore(tmp_path / "out", "scale", "sim")
    with pytest.raises(DaskError, match=f"tcp://127.0.0.1:{port}.*cannot reach the scheduler"):
        run_specs(scale.specs("sim", [3.0], 1), store, workers=1, desc="x", dask=f"tcp://127.0.0.1:{port}")
    assert store.done_keys() == set()
