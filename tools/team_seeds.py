"""Twenty seeded 3 v 3 team games on perimeter-sim (lockstep) against their first-order team games.

``python tools/team_seeds.py [--seeds 20]`` prints how many of the seeded configurations (``[teams]``
generator of mission/teams.toml, seeds 1..N) end with the first-order game's number of captures, which
differ (seed, captures on vehicles, first-order captures), the median real-time factor and the closest two
defenders came (issue 24's target: at least 90 % the same). About a minute per ten games on two cores.
"""

from __future__ import annotations

import argparse
import statistics

from mission.bench.team_loop import team_scenario
from perimeter_mav.runner.processes import SimPool
from perimeter_mav.runner.team_games import run_team_sim_game


def main() -> int:
    """Play the seeds and print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="seeds 1..N (default 20)")
    args = parser.parse_args()
    rows = []
    with SimPool() as pool:
        for seed in range(1, args.seeds + 1):
            r = run_team_sim_game(team_scenario(3, 3, seed), log=lambda _m: None, pool=pool)
            fo = r.first_order
            assert fo is not None and r.loop is not None
            rows.append(
                (seed, r.captures, fo.captures, r.loop.realtime_factor, r.closest_defenders_m, r.error)
            )
    differ = [(s, a, b) for s, a, b, *_ in rows if a != b]
    closest = [x[4] for x in rows if x[4] is not None]
    print(
        f"same captures {len(rows) - len(differ)} of {len(rows)}; differ (seed, vehicles, first order): {differ}; "
        f"real-time factor median {statistics.median(x[3] for x in rows):.1f}x; "
        f"closest defenders {min(closest):.2f} m; errors {[x[5] for x in rows if x[5]]}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
