"""Speed of the JSBSim quad: the real-time factor ``perimeter-mav bench sim`` reports as ``jsbsim_realtime_factor``.

Run: ``/work/venv/bin/python -m sim.jsbsim.bench``. Like ``tools/bench/bench_sim.py``: one quad flies a
climb, a square at the speed limit with yaw changes, a velocity leg and a return, in ``step(chunk_s)``
calls, reading ``state`` after every call; vehicle construction and a 1 s warm-up run are excluded.
"""

from __future__ import annotations

import json
import statistics
import time

import numpy as np

from sim.models import make_vehicle
from sim.vehicle import MotionRef

_LEGS = (
    MotionRef(pos_ned_m=np.array([0.0, 0.0, -10.0])),
    MotionRef(pos_ned_m=np.array([30.0, 0.0, -10.0]), yaw_rad=0.0),
    MotionRef(pos_ned_m=np.array([30.0, 30.0, -12.0]), yaw_rad=1.57),
    MotionRef(vel_ned_mps=np.array([-5.0, 0.0, 0.0])),
    MotionRef(pos_ned_m=np.array([0.0, 0.0, -5.0]), yaw_rad=0.0),
)


def _one_run(sim_s: float, chunk_s: float, physics_hz: float) -> float:
    """Wall-clock seconds for ``sim_s`` of the manoeuvre on a fresh JSBSim quad (construction excluded)."""
    v = make_vehicle("quad", fdm="jsbsim", physics_hz=physics_hz)
    n = round(sim_s / chunk_s)
    per_leg = max(1, n // len(_LEGS))
    v.set_armed(True)
    t0 = time.perf_counter()
    for i in range(n):
        if i % per_leg == 0 and i // per_leg < len(_LEGS):
            v.command(_LEGS[i // per_leg])
        v.step(chunk_s)
        _ = v.state
    return time.perf_counter() - t0


def jsbsim_realtime_factor(
    sim_s: float = 10.0, *, chunk_s: float = 0.02, physics_hz: float = 1000.0, repeats: int = 1
) -> float:
    """Simulated seconds per wall-clock second of one JSBSim quad (median of ``repeats`` after a warm-up)."""
    _one_run(1.0, chunk_s, physics_hz)  # warm-up: loads jsbsim, numba kernels from their cache
    wall = statistics.median(_one_run(sim_s, chunk_s, physics_hz) for _ in range(max(1, repeats)))
    return sim_s / wall


def main() -> None:
    """Print the factor and the microseconds per physics step as JSON."""
    sim_s = 10.0
    rtf = jsbsim_realtime_factor(sim_s, repeats=3)
    print(
        json.dumps({"jsbsim_realtime_factor": rtf, "jsbsim_us_per_physics_step": 1e3 / rtf, "sim_s": sim_s})
    )


if __name__ == "__main__":
    main()
