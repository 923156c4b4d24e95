"""Every benchmark of the project, in one place; ``perimeter-mav bench NAME [--json]`` runs one.

| name | module | what it measures |
| --- | --- | --- |
| solver | ``solver`` | the breaching-point solver, scalar and vectorised |
| team | ``team`` | the team game per tick: payoff matrix + assignment at 10 v 10 and 100 v 100, one game |
| physics | ``physics`` | the vehicles' physics + controllers alone (native quad, rover, JSBSim quad) |
| sim | ``vehicle`` | one whole simulated vehicle in lockstep: physics, autopilot, telemetry encoding |
| loop | ``loop`` | the cross-feedback loop over MAVLink against two lockstep perimeter-sim processes |
| team-loop | ``team_loop`` | a team game N v M on two lockstep perimeter-sim ``--count`` processes: real-time factor, start, latency |
| recorder | ``recorder`` | the Rerun recorder's cost per tick |
| soak | ``soak`` | many games in one process: descriptors, threads, memory flat |
| faults | ``faults`` | games over lossy links: completion share (realtime), bit-for-bit (lockstep) |
| experiment | ``experiment`` | sweep throughput: fixed cost per run and runs per minute, fresh vs reused vehicles |
| firmware | ``firmware`` | the demo K times on real ArduPilot / PX4 firmware on perimeter-sim's physics: l_d/R spread, x real time |

Benchmarks sit above the library and the simulator (they import both), like the experiments.
"""
