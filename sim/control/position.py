"""The autopilot-style position controller front end: a reference shaper with speed/acceleration limits.

Given a motion target (any combination of position, velocity, acceleration, yaw and yaw rate, in local NED)
it produces a reference ``(pos, vel, acc, yaw, yaw_rate)`` that respects the limits a flight stack
enforces (ArduPilot ``WPNAV_SPEED`` / ``WPNAV_SPEED_UP`` / ``WPNAV_SPEED_DN`` / ``WPNAV_ACCEL``, PX4
``MPC_XY_VEL_MAX`` / ``MPC_Z_VEL_MAX_UP`` / ``MPC_Z_VEL_MAX_DN`` / ``MPC_ACC_HOR``), for the SO(3) tracking
controller to follow.

Algorithm, per controller tick of ``dt``:

1. Moving targets advance: with velocity given, the position target moves at that velocity; with
   acceleration given (and velocity or nothing else), the velocity target integrates it.
2. Desired velocity = velocity feed-forward + a "sqrt profile" toward the position target (horizontal as a
   2-D vector, vertical separately): ``v = sqrt(2 a_s (e - e_l / 2))`` beyond ``e_l = a_s / k^2`` and
   ``v = k e`` inside it, with ``a_s = 0.9 a_max`` (10 % acceleration margin so the reference can always
   follow the profile), never more than ``e / dt``. This is the braking curve: far targets are approached
   at the speed limit and stopped without overshoot.
3. Desired velocity is clamped to ``max_speed_xy`` (vector norm) and ``[-max_speed_up, max_speed_down]``.
4. The reference velocity moves to the desired one, at most ``max_accel * dt`` per tick (vector norm
   horizontally). The reference acceleration is that change over ``dt``: bounded, piecewise continuous.
5. The reference position integrates the reference velocity (trapezoid, exact for the constant
   acceleration over the tick) and never goes below the ground (``z_ned <= 0``).

Yaw moves toward a yaw target at ``min(3 |error|, max_yaw_rate)`` (rad/s), or at a given, clamped rate.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# ---- shaper state vector layout (float64[N_S]) ----
S_POS = 0  # reference pos_ned_m (3)
S_VEL = 3  # reference vel_ned_mps (3)
S_ACC = 6  # reference acc_ned_mps2 (3)
S_YAW = 9  # reference yaw_rad
S_YAW_RATE = 10  # reference yaw_rate_radps
T_POS = 11  # target pos_ned_m (3)
T_VEL = 14  # target vel_ned_mps (3)
T_ACC = 17  # target acc_ned_mps2 (3)
T_YAW = 20  # target yaw_rad
T_YAW_RATE = 21  # target yaw_rate_radps
F_POS = 22  # 1.0 when the target has a position
F_VEL = 23
F_ACC = 24
F_YAW = 25
F_YAW_RATE = 26
N_S = 27

# ---- limits vector layout (float64[N_L]) ----
L_VXY = 0  # max_speed_xy_mps
L_VUP = 1  # max_speed_up_mps
L_VDN = 2  # max_speed_down_mps
L_AXY = 3  # max_accel_xy_mps2
L_AZ = 4  # max_accel_z_mps2
L_YAW_RATE = 5  # max_yaw_rate_radps
L_KXY = 6  # shaper_kpos_xy_per_s
L_KZ = 7  # shaper_kpos_z_per_s
N_L = 8

YAW_GAIN_PER_S = 3.0
STOP_ACCEL_FRACTION = 0.9


@numba.njit(cache=True)
def wrap_pi(a: float) -> float:
    """Wrap an angle (rad) to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True)
def sqrt_profile(err_m: float, k_per_s: float, accel_mps2: float, dt_s: float) -> float:
    """Speed (m/s, >= 0) toward a target ``err_m >= 0`` away that can brake to rest at ``accel_mps2``.

    Linear ``k e`` close in, ``sqrt(2 a (e - a / 2k^2))`` farther out (continuous, ArduPilot's
    sqrt_controller), and never more than ``e / dt`` so one tick cannot step past the target.
    """
    if err_m <= 0.0:
        return 0.0
    e_lin = accel_mps2 / (k_per_s * k_per_s)
    v = math.sqrt(2.0 * accel_mps2 * (err_m - 0.5 * e_lin)) if err_m > e_lin else k_per_s * err_m
    return min(v, err_m / dt_s)


@numba.njit(cache=True)
def shaper_reset(s: np.ndarray, pos_ned_m: np.ndarray, yaw_rad: float, keep_target: bool) -> None:
    """Put the reference at rest at ``pos_ned_m`` (m) / ``yaw_rad`` (rad).

    Without ``keep_target`` the target also becomes "hold here".
    """
    for i in range(3):
        s[S_POS + i] = pos_ned_m[i]
        s[S_VEL + i] = 0.0
        s[S_ACC + i] = 0.0
    if s[S_POS + 2] > 0.0:
        s[S_POS + 2] = 0.0
    s[S_YAW] = yaw_rad
    s[S_YAW_RATE] = 0.0
    if not keep_target:
        for i in range(3):
            s[T_POS + i] = s[S_POS + i]
            s[T_VEL + i] = 0.0
            s[T_ACC + i] = 0.0
        s[T_YAW] = yaw_rad
        s[T_YAW_RATE] = 0.0
        s[F_POS] = 1.0
        s[F_VEL] = 0.0
        s[F_ACC] = 0.0
        s[F_YAW] = 1.0
        s[F_YAW_RATE] = 0.0


@numba.njit(cache=True)
def shaper_step(s: np.ndarray, lim: np.ndarray, dt_s: float) -> None:
    """Advance the shaped reference in ``s`` (layout ``S_*/T_*/F_*``) by one tick ``dt_s`` (s).

    ``lim`` holds the limits (layout ``L_*``; m/s, m/s^2, rad/s, 1/s).
    """
    has_pos = s[F_POS] > 0.5
    has_vel = s[F_VEL] > 0.5
    has_acc = s[F_ACC] > 0.5

    # 1. moving targets
    if has_acc and (has_vel or not has_pos):
        if not has_vel:
            # acceleration only: integrate from the current reference velocity
            for i in range(3):
                s[T_VEL + i] = s[S_VEL + i]
        for i in range(3):
            s[T_VEL + i] += s[T_ACC + i] * dt_s
    if has_vel and has_pos:
        for i in range(3):
            s[T_POS + i] += s[T_VEL + i] * dt_s
        if s[T_POS + 2] > 0.0:
            s[T_POS + 2] = 0.0

    # 2. desired velocity
    vff_n = 0.0
    vff_e = 0.0
    vff_d = 0.0
    if has_vel or (has_acc and not has_pos):
        vff_n = s[T_VEL]
        vff_e = s[T_VEL + 1]
        vff_d = s[T_VEL + 2]
    vd_n = vff_n
    vd_e = vff_e
    vd_d = vff_d
    if has_pos:
        en = s[T_POS] - s[S_POS]
        ee = s[T_POS + 1] - s[S_POS + 1]
        ed = s[T_POS + 2] - s[S_POS + 2]
        dist = math.sqrt(en * en + ee * ee)
        if dist > 0.0:
            sp = sqrt_profile(dist, lim[L_KXY], STOP_ACCEL_FRACTION * lim[L_AXY], dt_s)
            vd_n += sp * en / dist
            vd_e += sp * ee / dist
        spz = sqrt_profile(abs(ed), lim[L_KZ], STOP_ACCEL_FRACTION * lim[L_AZ], dt_s)
        vd_d += spz if ed > 0.0 else -spz

    # 3. speed limits
    sxy = math.sqrt(vd_n * vd_n + vd_e * vd_e)
    if sxy > lim[L_VXY]:
        vd_n *= lim[L_VXY] / sxy
        vd_e *= lim[L_VXY] / sxy
    vd_d = max(-lim[L_VUP], min(lim[L_VDN], vd_d))

    # 4. acceleration limits
    dvn = vd_n - s[S_VEL]
    dve = vd_e - s[S_VEL + 1]
    dvd = vd_d - s[S_VEL + 2]
    dxy = math.sqrt(dvn * dvn + dve * dve)
    max_dxy = lim[L_AXY] * dt_s
    if dxy > max_dxy:
        dvn *= max_dxy / dxy
        dve *= max_dxy / dxy
    max_dz = lim[L_AZ] * dt_s
    dvd = max(-max_dz, min(max_dz, dvd))

    # 5. integrate
    v0n = s[S_VEL]
    v0e = s[S_VEL + 1]
    v0d = s[S_VEL + 2]
    s[S_VEL] = v0n + dvn
    s[S_VEL + 1] = v0e + dve
    s[S_VEL + 2] = v0d + dvd
    s[S_ACC] = dvn / dt_s
    s[S_ACC + 1] = dve / dt_s
    s[S_ACC + 2] = dvd / dt_s
    s[S_POS] += 0.5 * (v0n + s[S_VEL]) * dt_s
    s[S_POS + 1] += 0.5 * (v0e + s[S_VEL + 1]) * dt_s
    s[S_POS + 2] += 0.5 * (v0d + s[S_VEL + 2]) * dt_s
    if s[S_POS + 2] > 0.0:
        s[S_POS + 2] = 0.0
        if s[S_VEL + 2] > 0.0:
            s[S_VEL + 2] = 0.0
            s[S_ACC + 2] = 0.0

    # yaw
    ymax = lim[L_YAW_RATE]
    rate = 0.0
    if s[F_YAW] > 0.5:
        if s[F_YAW_RATE] > 0.5:
            s[T_YAW] = wrap_pi(s[T_YAW] + s[T_YAW_RATE] * dt_s)
            rate = s[T_YAW_RATE]
        err = wrap_pi(s[T_YAW] - s[S_YAW])
        rate += YAW_GAIN_PER_S * err
        if abs(rate * dt_s) > abs(err) and s[F_YAW_RATE] < 0.5:
            rate = err / dt_s
    elif s[F_YAW_RATE] > 0.5:
        rate = s[T_YAW_RATE]
    rate = max(-ymax, min(ymax, rate))
    s[S_YAW_RATE] = rate
    s[S_YAW] = wrap_pi(s[S_YAW] + rate * dt_s)


def limits_vector(
    *,
    max_speed_xy_mps: float,
    max_speed_up_mps: float,
    max_speed_down_mps: float,
    max_accel_xy_mps2: float,
    max_accel_z_mps2: float,
    max_yaw_rate_radps: float,
    shaper_kpos_xy_per_s: float,
    shaper_kpos_z_per_s: float,
) -> np.ndarray:
    """Pack the shaper limits (m/s, m/s^2, rad/s, 1/s) into the float64 vector ``shaper_step`` reads."""
    lim = np.zeros(N_L)
    lim[L_VXY] = max_speed_xy_mps
    lim[L_VUP] = max_speed_up_mps
    lim[L_VDN] = max_speed_down_mps
    lim[L_AXY] = max_accel_xy_mps2
    lim[L_AZ] = max_accel_z_mps2
    lim[L_YAW_RATE] = max_yaw_rate_radps
    lim[L_KXY] = shaper_kpos_xy_per_s
    lim[L_KZ] = shaper_kpos_z_per_s
    return lim
