"""Soak: many lockstep games back to back in one process; file descriptors, threads and memory must stay flat.

    perimeter-mav bench soak [--games 50] [--json]      (or python -m mission.bench.soak ...)

Each game starts its two perimeter-sim processes, plays the R = 3 m game in lockstep and stops them, as the
experiments do. After every game the runner process's open descriptors (/proc/self/fd), threads
(/proc/self/task) and resident memory (VmRSS) are read. Reported: the figures after the first few games
(the baseline, once caches and the numba kernels are loaded) and after the last one, RSS growth in percent,
and the outcome of every game (they must all be the same: lockstep is deterministic).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from perimeter_mav.runner.demo import run_sim_game
from perimeter_mav.scenario import from_mapping

WARMUP_GAMES = 3


def _figures() -> dict[str, float]:
    fds = len(os.listdir("/proc/self/fd"))
    threads = len(os.listdir("/proc/self/task"))
    rss_kb = 0.0
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                rss_kb = float(line.split()[1])
    return {"fds": fds, "threads": threads, "rss_mb": rss_kb / 1024.0}


def main(argv: list[str] | None = None) -> int:
    """Run the soak and print its figures."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--games", type=int, default=50)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    s = from_mapping({"game": {"R_m": 3.0, "r0_over_R": 2.0}, "defender": {"takeoff_altitude_m": 2.0}})
    rows = []
    outcomes = set()
    t0 = time.monotonic()
    for k in range(args.games):
        res = run_sim_game(s, lockstep=True, log=lambda _m: None).to_json()
        if res.get("error"):
            raise SystemExit(f"game {k}: {res['error']}")
        outcomes.add((res["terminal_event"], res["t_final_s"], res["l_d_over_R"]))
        rows.append(_figures())
        if not args.json:
            print(f"game {k + 1:3d}: {rows[-1]}", flush=True)
    base = rows[min(WARMUP_GAMES, len(rows)) - 1]
    last = rows[-1]
    out = {
        "games": args.games,
        "wall_s": time.monotonic() - t0,
        "baseline_after_game": min(WARMUP_GAMES, len(rows)),
        "fds_baseline": base["fds"],
        "fds_last": last["fds"],
        "threads_baseline": base["threads"],
        "threads_last": last["threads"],
        "rss_mb_baseline": base["rss_mb"],
        "rss_mb_last": last["rss_mb"],
        "rss_growth_pct": 100.0 * (last["rss_mb"] - base["rss_mb"]) / base["rss_mb"],
        "distinct_outcomes": len(outcomes),
    }
    print(json.dumps(out) if args.json else "\n".join(f"{k}: {v}" for k, v in out.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
