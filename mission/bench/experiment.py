"""Experiment throughput: a fixed reduced full-stack sweep, on fresh vehicles per run and on reused ones.

    perimeter-mav bench experiment [--json] [--workers N] [--full]     (or python -m mission.bench.experiment)

The sweep is the scale experiment on the sim model at radii 3, 4, 5, 6 m, 2 trials each (8 runs), with the
local default of ``perimeter-mav experiment`` (its worker count). It runs twice in this session: once with
``--fresh-vehicles`` (two perimeter-sim processes started per run: the way before vehicle reuse) and once
as the default (each worker's pair reset between its runs). Per run, the *fixed cost* is its wall time
minus its game's share (the lockstep game loop's wall time): start or reset of the vehicles, connect,
arm, take-off and start procedure, first-order reference, the worker's own start. Reported per mode: the
median and mean fixed cost, runs per minute, the sweep's wall time; top-level ``fixed_cost_s_per_run``
and ``runs_per_min`` are the default's. ``--full`` also runs the full 22 x 3 scale sweep (default mode)
and reports its wall time as ``full_sweep_wall_s``. Each sweep also says how contended the machine was
(``host_steal_pct``, ``cpu_busy_pct``: mission/bench/host.py).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from typing import Any

from mission.bench.host import HostSampler
from mission.experiments import scale
from mission.experiments.cli import DEFAULT_WORKERS, run_specs
from mission.experiments.store import ResultStore

RADII_M = [3.0, 4.0, 5.0, 6.0]
TRIALS = 2


def _sweep(radii: list[float], trials: int, *, workers: int, reuse: bool, label: str) -> dict[str, Any]:
    specs = [replace(s, reuse=reuse, record_traj=False) for s in scale.specs("sim", radii, trials)]
    with tempfile.TemporaryDirectory(prefix="perimeter-bench-") as tmp:
        store = ResultStore(tmp, "scale", "sim")
        t0 = time.monotonic()
        with HostSampler() as host:
            ok, failed, interrupted = run_specs(specs, store, workers=workers, desc=label)
        wall_s = time.monotonic() - t0
        rows = store.rows()
    if failed or interrupted or ok != len(specs):
        raise SystemExit(f"bench experiment: {label}: {ok}/{len(specs)} runs ok, {failed} failed")
    fixed = [r["wall_s"] - r["sim_game_wall_s"] for r in rows]
    game = [r["sim_game_wall_s"] for r in rows]
    return {
        "runs": len(rows),
        "wall_s": wall_s,
        "runs_per_min": 60.0 * len(rows) / wall_s,
        "fixed_cost_s_per_run": statistics.fmean(fixed),
        "fixed_cost_s_median": statistics.median(fixed),
        "game_wall_s_per_run": statistics.fmean(game),
        "game_realtime_factor_median": statistics.median(r["sim_realtime_factor"] for r in rows),
        **(host.result or {}),  # how contended the machine was (mission/bench/host.py)
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures."""
    p = argparse.ArgumentParser(prog="perimeter-mav bench experiment", description=__doc__.split("\n\n")[0])
    p.add_argument("--workers", type=int, default=DEFAULT_WORKERS, help=f"default {DEFAULT_WORKERS}")
    p.add_argument("--full", action="store_true", help="also time the full 22 x 3 scale sweep")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if args.workers < 1:
        p.error(f"--workers {args.workers}: must be >= 1")
    fresh = _sweep(RADII_M, TRIALS, workers=args.workers, reuse=False, label="fresh vehicles")
    reuse = _sweep(RADII_M, TRIALS, workers=args.workers, reuse=True, label="reused vehicles")
    out: dict[str, Any] = {
        "sweep": f"scale sim, R = {', '.join(f'{r:g}' for r in RADII_M)} m x {TRIALS} trials",
        "workers": args.workers,
        "fixed_cost_s_per_run": reuse["fixed_cost_s_per_run"],
        "runs_per_min": reuse["runs_per_min"],
        "fixed_cost_ratio_fresh_over_reuse": fresh["fixed_cost_s_per_run"] / reuse["fixed_cost_s_per_run"],
        "reuse": reuse,
        "fresh": fresh,
    }
    if args.full:
        full = _sweep(list(scale.RADII_M), 3, workers=args.workers, reuse=True, label="full sweep")
        out["full_sweep_wall_s"] = full["wall_s"]
        out["full"] = full
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            if isinstance(v, dict):
                print(f"{k}: " + ", ".join(f"{kk} {vv:.3g}" for kk, vv in v.items()))
            else:
                print(f"{k}: {v:.3g}" if isinstance(v, float) else f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
