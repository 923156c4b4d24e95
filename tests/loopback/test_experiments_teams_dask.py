"""The team experiment on a real Dask cluster (the scale experiment's fixture): rows as a local run's."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from mission.experiments import teams
from mission.experiments.teamrun import teams_experiment
from tests.loopback.test_experiments_dask import cluster  # noqa: F401  (the fixture)

pytestmark = [pytest.mark.loopback, pytest.mark.slow]


@pytest.mark.extended  # the cluster path of run_specs is in the default suite through experiment scale / compare
def test_teams_on_a_cluster_are_the_local_runs(tmp_path: Path, cluster: Any) -> None:  # noqa: F811
    address, _workers = cluster
    out = tmp_path / "dask"
    assert teams_experiment(sizes=[2, 3], trials=2, out_dir=str(out), dask=address) == 0
    rows = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    assert sorted(r["key"] for r in rows) == sorted(
        s.key for s in teams.specs([2, 3], 2, list(teams.POLICIES))
    )
    for r in rows:
        local = teams.execute(teams.TeamRunSpec(r["size"], r["trial"], r["seed"], r["policy"]), "")
        for k in ("captures", "breaches", "guaranteed_captures", "t_final_s", "ticks", "switches"):
            assert r[k] == local[k], (r["key"], k)
    assert (out / "summary.csv").exists()


@pytest.mark.extended  # 4 games on vehicles through the cluster (the local sim run is in the default suite)
def test_teams_on_vehicles_on_a_cluster_are_the_local_runs(tmp_path: Path, cluster: Any) -> None:  # noqa: F811
    address, _workers = cluster
    out = tmp_path / "dask-sim"
    rc = teams_experiment(
        model="sim", sizes=[1, 2], trials=2, policies=["matching"], out_dir=str(out), dask=address
    )
    assert rc == 0
    rows = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    assert sorted(r["key"] for r in rows) == sorted(
        s.key for s in teams.specs([1, 2], 2, ["matching"], "sim")
    )
    assert (out / "sim_vs_point.csv").exists()
    # each worker thread keeps its own pool: a run's numbers are a local run's on fresh vehicles
    r = next(r for r in rows if r["size"] == 2)
    local = teams.execute(
        teams.TeamRunSpec(2, r["trial"], r["seed"], "matching", model="sim", reuse=False), ""
    )
    for k in ("captures", "breaches", "fo_captures", "t_final_s", "sim_ticks", "switches"):
        assert r[k] == local[k], k
