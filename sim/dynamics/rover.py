"""Ground vehicle: a planar unicycle on the ground plane ``z_ned = 0``.

State (float64[N_R]): north, east (m), yaw (rad, from north toward east), forward speed ``v`` (m/s),
yaw rate ``r`` (rad/s), and the last step's kinematic acceleration (north, east, m/s^2).

Actuator model per step ``dt`` given commands ``(v_cmd, r_cmd)``:

- ``v_cmd`` is clamped to ``[-max_speed, max_speed]``; ``v`` moves toward it by at most
  ``max_accel * dt`` (acceleration limit, exact);
- ``r_cmd`` is clamped to ``+-max_yaw_rate``; ``r`` follows it with a first-order lag ``tau``
  (exact discretisation), so ``|r| <= max_yaw_rate`` always;
- position advances along the mid-step heading with the mid-step speed (second order in ``dt``).
"""

from __future__ import annotations

import math

import numpy as np

from sim.dynamics.jitcache import kernel
from sim.vehicle import FloatArray

R_N = 0
R_E = 1
R_YAW = 2
R_V = 3
R_R = 4
R_ACC_N = 5
R_ACC_E = 6
N_R = 7

# ---- rover parameter vector layout (float64[N_RP]) ----
RP_TAU_YAW = 0  # yaw_rate_time_constant_s
RP_VMAX = 1  # max_speed_mps
RP_AMAX = 2  # max_accel_mps2
RP_RMAX = 3  # max_yaw_rate_radps
RP_K_HEADING = 4  # heading_gain_per_s
RP_K_POS = 5  # pos_gain_per_s
RP_ARRIVE = 6  # arrive_radius_m
N_RP = 7


def rover_initial_state(north_m: float, east_m: float, yaw_rad: float) -> FloatArray:
    """A rover state at rest at (north_m, east_m) (m) with heading ``yaw_rad`` (rad)."""
    x = np.zeros(N_R)
    x[R_N] = north_m
    x[R_E] = east_m
    x[R_YAW] = yaw_rad
    return x


@kernel
def rover_step(x: FloatArray, v_cmd_mps: float, r_cmd_radps: float, rp: FloatArray, dt_s: float) -> None:
    """Advance the unicycle state ``x`` in place by ``dt_s`` (s) under speed / yaw-rate commands."""
    vmax = rp[RP_VMAX]
    rmax = rp[RP_RMAX]
    vc = max(-vmax, min(vmax, v_cmd_mps))
    rc = max(-rmax, min(rmax, r_cmd_radps))
    v0 = x[R_V]
    dv_max = rp[RP_AMAX] * dt_s
    v1 = v0 + max(-dv_max, min(dv_max, vc - v0))
    r0 = x[R_R]
    r1 = rc + (r0 - rc) * math.exp(-dt_s / rp[RP_TAU_YAW])
    r1 = max(-rmax, min(rmax, r1))
    yaw0 = x[R_YAW]
    yaw_mid = yaw0 + 0.25 * (r0 + r1) * dt_s
    v_mid = 0.5 * (v0 + v1)
    x[R_N] += v_mid * math.cos(yaw_mid) * dt_s
    x[R_E] += v_mid * math.sin(yaw_mid) * dt_s
    yaw1 = yaw0 + 0.5 * (r0 + r1) * dt_s
    x[R_YAW] = (yaw1 + math.pi) % (2.0 * math.pi) - math.pi
    vn0 = v0 * math.cos(yaw0)
    ve0 = v0 * math.sin(yaw0)
    x[R_ACC_N] = (v1 * math.cos(yaw1) - vn0) / dt_s
    x[R_ACC_E] = (v1 * math.sin(yaw1) - ve0) / dt_s
    x[R_V] = v1
    x[R_R] = r1
