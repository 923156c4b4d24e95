"""``perimeter-mav bench loop``: the cross-feedback loop against two lockstep perimeter-sim processes.

Decision latency: from the arrival of the newer of the two paired states to the last setpoint of the tick
leaving the socket (both players decide in that interval). Game real-time factor: game time over wall time of
the game phase (start procedure excluded), with both vehicles stepping in lockstep over loopback UDP.
``host_steal_pct`` / ``cpu_busy_pct``: how contended the machine was meanwhile (mission/bench/host.py).
"""

from __future__ import annotations

import statistics
from importlib.resources import files

from mission.bench.host import HostSampler
from perimeter_mav.runner.demo import run_sim_game
from perimeter_mav.scenario import load_scenario

#: Where the decision latency goes, and the runner's CPU per tick (the game result's ``loop`` keys).
BREAKDOWN = (
    "state_to_decision_us_median",
    "decision_compute_us_median",
    "send_us_median",
    "runner_cpu_ms_per_tick",
)


def run(repeats: int = 3, autopilot: str = "ardupilot") -> dict[str, float]:
    """Median over ``repeats`` demo games of the loop's figures."""
    scenario = load_scenario(str(files("mission") / "demo.toml"))
    med: list[float] = []
    p99: list[float] = []
    rtf: list[float] = []
    parts: dict[str, list[float]] = {k: [] for k in BREAKDOWN}
    with HostSampler() as host:
        for _ in range(repeats):
            res = run_sim_game(scenario, lockstep=True, autopilot=autopilot, log=lambda _m: None)
            loop = res.loop
            if not loop.ticks:
                raise RuntimeError(f"the benchmark game did not run: {res.error}")
            assert loop.decision_latency_us_median is not None and loop.decision_latency_us_p99 is not None
            assert loop.realtime_factor is not None
            med.append(loop.decision_latency_us_median)
            p99.append(loop.decision_latency_us_p99)
            rtf.append(loop.realtime_factor)
            for key in BREAKDOWN:
                value = getattr(loop, key)
                if value is not None:
                    parts[key].append(value)
    return {
        "decision_latency_us_median": statistics.median(med),
        "decision_latency_us_p99": statistics.median(p99),
        "game_realtime_factor": statistics.median(rtf),
        "games": float(repeats),
        "loop_rate_hz": scenario.loop_rate_hz,
        **{key: statistics.median(v) for key, v in parts.items() if v},
        **(host.result or {}),  # how contended the machine was (mission/bench/host.py)
    }
