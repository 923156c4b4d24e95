"""Cross-check manoeuvres flown on both backends (native numba model and JSBSim) with step-response metrics.

Run ``/work/venv/bin/python -m sim.jsbsim.crosscheck`` to print the table in docs/jsbsim-and-wind.md.
Each manoeuvre starts from rest (hovering at 10 m unless it is the climb from the ground), commands one
target through :meth:`command` and records ``state`` every ``SAMPLE_S``; :func:`step_metrics` reduces
the commanded axis to final value, overshoot, 10-90 % rise time and 2 % settling time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sim.models import make_vehicle
from sim.rotation import rot_from_quat, yaw_of_quat_wxyz
from sim.vehicle import FloatArray, MotionRef
from sim.wind import WindConfig

SAMPLE_S = 0.02
HOVER_NED_M = np.array([0.0, 0.0, -10.0])


@dataclass(frozen=True, slots=True)
class Manoeuvre:
    """A commanded manoeuvre: start position, the target, which state axis to score, duration."""

    name: str
    start_ned_m: tuple[float, float, float]
    target: MotionRef
    axis: str  # "n", "e", "d" (position, m) or "yaw" (rad)
    duration_s: float


MANOEUVRES = (
    Manoeuvre("hover", (0.0, 0.0, -10.0), MotionRef(pos_ned_m=HOVER_NED_M), "d", 6.0),
    Manoeuvre("step_north_5m", (0.0, 0.0, -10.0), MotionRef(pos_ned_m=np.array([5.0, 0.0, -10.0])), "n", 8.0),
    Manoeuvre("step_east_5m", (0.0, 0.0, -10.0), MotionRef(pos_ned_m=np.array([0.0, 5.0, -10.0])), "e", 8.0),
    Manoeuvre("step_down_5m", (0.0, 0.0, -10.0), MotionRef(pos_ned_m=np.array([0.0, 0.0, -5.0])), "d", 8.0),
    Manoeuvre("climb_0_to_10m", (0.0, 0.0, 0.0), MotionRef(pos_ned_m=HOVER_NED_M), "d", 10.0),
    Manoeuvre(
        "yaw_90deg", (0.0, 0.0, -10.0), MotionRef(pos_ned_m=HOVER_NED_M, yaw_rad=math.pi / 2), "yaw", 6.0
    ),
)


@dataclass(frozen=True, slots=True)
class Trace:
    """A recorded run: times (s), positions (m, NED), yaw (rad), thrust (N), on_ground flags."""

    t_s: FloatArray
    pos_ned_m: FloatArray
    yaw_rad: FloatArray
    tilt_rad: FloatArray
    thrust_n: FloatArray
    on_ground: NDArray[np.bool_]


def _yaw_tilt(q: FloatArray) -> tuple[float, float]:
    r22 = rot_from_quat(q[0], q[1], q[2], q[3])[8]
    return yaw_of_quat_wxyz(q), math.acos(max(-1.0, min(1.0, r22)))


def fly(
    fdm: str, m: Manoeuvre, *, wind: WindConfig | None = None, params: dict[str, float] | None = None
) -> Trace:
    """Fly manoeuvre ``m`` on backend ``fdm`` (armed from the start) and record it every ``SAMPLE_S``."""
    v = make_vehicle("quad", fdm=fdm, wind=wind, params=params)
    v.set_armed(True)
    v.reset(np.array(m.start_ned_m), 0.0)
    v.command(m.target)
    n = round(m.duration_s / SAMPLE_S)
    t, pos, yaw, tilt, thrust, gnd = [], [], [], [], [], []
    for _ in range(n):
        v.step(SAMPLE_S)
        s = v.state
        y, ti = _yaw_tilt(s.quat_wxyz)
        t.append(s.t_s)
        pos.append(s.pos_ned_m)
        yaw.append(y)
        tilt.append(ti)
        thrust.append(s.extra["thrust_n"])
        gnd.append(s.on_ground)
    return Trace(np.array(t), np.array(pos), np.array(yaw), np.array(tilt), np.array(thrust), np.array(gnd))


def step_metrics(t_s: FloatArray, y: FloatArray, y0: float, y1: float) -> dict[str, float]:
    """Final value, overshoot (% of the step), 10-90 % rise time (s), 2 % settling time (s) of ``y``."""
    t_rel = t_s - t_s[0] + (t_s[1] - t_s[0])
    step = y1 - y0
    if step == 0.0:
        return {"final": float(y[-1]), "max_dev": float(np.max(np.abs(y - y1)))}
    frac = (y - y0) / step
    i10 = int(np.argmax(frac >= 0.1))
    i90 = int(np.argmax(frac >= 0.9))
    outside = np.nonzero(np.abs(frac - 1.0) > 0.02)[0]
    settle = float(t_rel[outside[-1] + 1]) if len(outside) and outside[-1] + 1 < len(t_rel) else float("nan")
    return {
        "final": float(y[-1]),
        "overshoot_pct": float(max(0.0, (np.max(frac) - 1.0) * 100.0)),
        "rise_10_90_s": float(t_rel[i90] - t_rel[i10]),
        "settle_2pct_s": settle,
    }


def manoeuvre_metrics(fdm: str, m: Manoeuvre) -> dict[str, float]:
    """Metrics of one manoeuvre on one backend (the axis named in ``m``, plus hover thrust for hover)."""
    tr = fly(fdm, m)
    if m.axis == "yaw":
        out = step_metrics(tr.t_s, np.unwrap(tr.yaw_rad), 0.0, float(m.target.yaw_rad or 0.0))
        out["max_pos_dev_m"] = float(np.max(np.linalg.norm(tr.pos_ned_m - HOVER_NED_M, axis=1)))
        return out
    i = "ned".index(m.axis)
    y0 = m.start_ned_m[i]
    target = m.target.pos_ned_m
    assert target is not None
    out = step_metrics(tr.t_s, tr.pos_ned_m[:, i], y0, float(target[i]))
    out["final_thrust_n"] = float(tr.thrust_n[-1])
    return out


def main() -> None:
    """Print the cross-check table (both backends side by side)."""
    for m in MANOEUVRES:
        a = manoeuvre_metrics("native", m)
        b = manoeuvre_metrics("jsbsim", m)
        print(m.name)
        for k in a:
            print(f"  {k:16s} native {a[k]:12.6f}   jsbsim {b[k]:12.6f}   diff {b[k] - a[k]:+.2e}")


if __name__ == "__main__":
    main()
