"""The simulated vehicles' physics + controllers (``sim.models``) in a tight loop, no autopilot, no MAVLink.

Run: ``perimeter-mav bench physics [--json]`` (or ``python -m mission.bench.physics``).

Each measurement simulates ``sim_s`` seconds of a realistic manoeuvre in ``step(chunk_s)`` calls (the
way the autopilot layer drives a model), reading ``state`` after every call, and reports the median
over ``repeats`` runs, after a warm-up run that triggers (or loads) the numba JIT compilation. The quad
flies a climb, a 30 m square at the speed limit with yaw changes, a velocity leg and a return, on the native
flight dynamics and on JSBSim (:func:`jsbsim_realtime_factor`, what ``bench sim`` reports as
``jsbsim_realtime_factor``); the rover drives a square.
"""

from __future__ import annotations

import json
import platform
import statistics
import time

import numpy as np

from sim.models import make_vehicle
from sim.vehicle import MotionRef

# quad: climb, then a 30 m square at the speed limit with yaw changes, then back and down
_QUAD_LEGS = (
    MotionRef(pos_ned_m=np.array([0.0, 0.0, -10.0])),
    MotionRef(pos_ned_m=np.array([30.0, 0.0, -10.0]), yaw_rad=0.0),
    MotionRef(pos_ned_m=np.array([30.0, 30.0, -12.0]), yaw_rad=1.57),
    MotionRef(vel_ned_mps=np.array([-5.0, 0.0, 0.0])),
    MotionRef(pos_ned_m=np.array([0.0, 0.0, -5.0]), yaw_rad=0.0),
)
_ROVER_LEGS = (
    MotionRef(pos_ned_m=np.array([15.0, 0.0, 0.0])),
    MotionRef(pos_ned_m=np.array([15.0, 15.0, 0.0])),
    MotionRef(vel_ned_mps=np.array([-1.5, -1.0, 0.0])),
    MotionRef(pos_ned_m=np.array([0.0, 0.0, 0.0])),
)


def _one_run(kind: str, physics_hz: float, sim_s: float, chunk_s: float, fdm: str = "native") -> float:
    """Wall-clock seconds to simulate ``sim_s`` of the manoeuvre (vehicle construction excluded)."""
    v = make_vehicle(kind, physics_hz=physics_hz, fdm=fdm)
    legs = _QUAD_LEGS if kind == "quad" else _ROVER_LEGS
    n = round(sim_s / chunk_s)
    per_leg = max(1, n // len(legs))
    v.set_armed(True)
    t0 = time.perf_counter()
    for i in range(n):
        if i % per_leg == 0 and i // per_leg < len(legs):
            v.command(legs[i // per_leg])
        v.step(chunk_s)
        _ = v.state
    return time.perf_counter() - t0


def run_bench(
    *, sim_s: float = 20.0, chunk_s: float = 0.02, physics_hz: float = 1000.0, repeats: int = 5
) -> dict[str, float]:
    """Real-time factors (simulated s per wall-clock s) of one quad and one rover, median of ``repeats``.

    Also returns microseconds per physics step (controller and shaper included) and the settings used.
    """
    out: dict[str, float] = {}
    for kind in ("quad", "rover"):
        _one_run(kind, physics_hz, 1.0, chunk_s)  # warm-up: JIT compile or cache load
        wall = statistics.median(_one_run(kind, physics_hz, sim_s, chunk_s) for _ in range(repeats))
        out[f"{kind}_realtime_factor"] = sim_s / wall
        out[f"{kind}_us_per_physics_step"] = wall / (sim_s * physics_hz) * 1e6
    out.update(sim_s=sim_s, chunk_s=chunk_s, physics_hz=physics_hz, repeats=float(repeats))
    return out


def jsbsim_realtime_factor(
    sim_s: float = 10.0, *, chunk_s: float = 0.02, physics_hz: float = 1000.0, repeats: int = 1
) -> float:
    """Simulated seconds per wall-clock second of one JSBSim quad (median of ``repeats`` after a warm-up)."""
    _one_run("quad", physics_hz, 1.0, chunk_s, "jsbsim")  # warm-up: loads jsbsim, numba kernels from cache
    wall = statistics.median(
        _one_run("quad", physics_hz, sim_s, chunk_s, "jsbsim") for _ in range(max(1, repeats))
    )
    return sim_s / wall


def run(*, repeats: int = 5) -> dict[str, float]:
    """``bench physics``: native quad and rover, and the JSBSim quad."""
    out = run_bench(repeats=repeats)
    rtf = jsbsim_realtime_factor(10.0, repeats=min(repeats, 3))
    out["jsbsim_realtime_factor"] = rtf
    out["jsbsim_us_per_physics_step"] = 1e3 / rtf
    return out


def main() -> None:
    """Print the figures as JSON."""
    print(json.dumps({"machine": platform.processor() or platform.machine(), **run()}, indent=2))


if __name__ == "__main__":
    main()
