"""Ground-vehicle guidance: turn toward the goal, drive along a braking speed profile, stop on arrival.

Target vector (float64[N_RT]): position north/east (m), velocity north/east (m/s), yaw (rad), yaw rate
(rad/s) and "given" flags. Per controller tick:

- position given: heading error ``e`` to the goal, ``r_cmd = k_h e``; ``v_cmd = min(v_max,
  sqrt_profile(d)) * max(0, cos e)`` (it slows to turn, turning in place when the goal is abeam or
  behind), and at most ``0.4 r_max d / |sin e|`` so the turn that reaches the goal needs no more than
  80 % of the yaw-rate limit (no orbiting); within ``arrive_radius_m`` it commands zero speed (and turns
  to the yaw target if given).
  With velocity also given the goal moves at that velocity.
- velocity only: follow its direction at its (clamped) speed, scaled by ``max(0, cos e)``.
- yaw / yaw rate only: turn in place.
- nothing: stop.
"""

from __future__ import annotations

import math

from sim.control.position import STOP_ACCEL_FRACTION, sqrt_profile, wrap_pi
from sim.dynamics.jitcache import kernel
from sim.dynamics.rover import R_E, R_N, R_YAW, RP_AMAX, RP_ARRIVE, RP_K_HEADING, RP_K_POS, RP_RMAX, RP_VMAX
from sim.vehicle import FloatArray

RT_POS = 0  # (2)
RT_VEL = 2  # (2)
RT_YAW = 4
RT_YAW_RATE = 5
RF_POS = 6
RF_VEL = 7
RF_YAW = 8
RF_YAW_RATE = 9
N_RT = 10


@kernel
def rover_control(x: FloatArray, tgt: FloatArray, rp: FloatArray, dt_s: float, cmd: FloatArray) -> None:
    """Speed (m/s) and yaw-rate (rad/s) commands into ``cmd[0:2]`` for the target ``tgt``.

    ``dt_s`` (s) is the controller period (moving targets advance by it).
    """
    has_pos = tgt[RF_POS] > 0.5
    has_vel = tgt[RF_VEL] > 0.5
    has_yaw = tgt[RF_YAW] > 0.5
    vmax = rp[RP_VMAX]
    k_h = rp[RP_K_HEADING]
    v_cmd = 0.0
    r_cmd = 0.0
    yaw = x[R_YAW]
    if has_pos:
        if has_vel:
            tgt[RT_POS] += tgt[RT_VEL] * dt_s
            tgt[RT_POS + 1] += tgt[RT_VEL + 1] * dt_s
        en = tgt[RT_POS] - x[R_N]
        ee = tgt[RT_POS + 1] - x[R_E]
        d = math.sqrt(en * en + ee * ee)
        if d > rp[RP_ARRIVE]:
            e = wrap_pi(math.atan2(ee, en) - yaw)
            r_cmd = k_h * e
            sp = sqrt_profile(d, rp[RP_K_POS], STOP_ACCEL_FRACTION * rp[RP_AMAX], dt_s)
            if has_vel:
                sp += math.sqrt(tgt[RT_VEL] ** 2 + tgt[RT_VEL + 1] ** 2)
            v_cmd = min(vmax, sp) * max(0.0, math.cos(e))
            # the circle through the goal tangent to the heading has radius d / (2 |sin e|); keep the
            # turn rate it needs within 80 % of max_yaw_rate so the rover cannot orbit the goal
            se = abs(math.sin(e))
            if se > 1e-9:
                v_cmd = min(v_cmd, 0.4 * rp[RP_RMAX] * d / se)
        elif has_yaw:
            r_cmd = k_h * wrap_pi(tgt[RT_YAW] - yaw)
    elif has_vel:
        vn = tgt[RT_VEL]
        ve = tgt[RT_VEL + 1]
        sp = math.sqrt(vn * vn + ve * ve)
        if sp > 1e-3:
            e = wrap_pi(math.atan2(ve, vn) - yaw)
            r_cmd = k_h * e
            v_cmd = min(vmax, sp) * max(0.0, math.cos(e))
        elif has_yaw:
            r_cmd = k_h * wrap_pi(tgt[RT_YAW] - yaw)
    elif has_yaw:
        r_cmd = k_h * wrap_pi(tgt[RT_YAW] - yaw)
    elif tgt[RF_YAW_RATE] > 0.5:
        r_cmd = tgt[RT_YAW_RATE]
    rmax = rp[RP_RMAX]
    cmd[0] = v_cmd
    cmd[1] = max(-rmax, min(rmax, r_cmd))
