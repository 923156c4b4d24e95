"""The autopilot-style position controller front end: a reference shaper with speed/acceleration limits.

Given a motion target (any combination of position, velocity, acceleration, yaw and yaw rate, in local NED)
it produces a reference ``(pos, vel, acc, yaw, yaw_rate)`` that respects the limits a flight stack
enforces (ArduPilot ``WPNAV_SPEED`` / ``WPNAV_SPEED_UP`` / ``WPNAV_SPEED_DN`` / ``WPNAV_ACCEL``, PX4
``MPC_XY_VEL_MAX`` / ``MPC_Z_VEL_MAX_UP`` / ``MPC_Z_VEL_MAX_DN`` / ``MPC_ACC_HOR``), for the SO(3) tracking
controller to follow.

Algorithm, per controller tick of ``dt`` (horizontal as a 2-D vector, vertical separately):

1. Moving targets advance: with velocity given, the position target moves at that velocity; with
   acceleration given (and velocity or nothing else), the velocity target integrates it (clamped to the
   speed limits) and the acceleration is fed forward while the target is inside them. With position and
   acceleration only, the acceleration is ignored.
2. Desired velocity = velocity feed-forward + a braking profile toward the position target:
   ``v = min(k e, v_b(e))`` where ``v_b`` is the speed from which a jerk-limited stop at deceleration
   ``a_s`` covers exactly ``e`` (``v^2 / 2a_s + v a_s / 2j = e``), ``a_s = 0.9 a_max`` (10 % margin so
   the reference can always follow the profile), never more than ``e / dt``. Far targets are approached
   at the speed limit and stopped without overshoot.
3. Desired velocity is clamped to ``max_speed_xy`` (vector norm) and ``[-max_speed_up, max_speed_down]``.
4. Desired acceleration = the same kind of braking profile on the velocity error (gain ``k_v``, jerk
   ``0.9 j``), clamped to ``max_accel_xy`` (vector norm) / ``max_accel_z``; the reference acceleration
   moves toward it by at most ``j dt`` (jerk limit). The jerk limit used is ``max(max_jerk,
   2 max_accel / s)``: with slower acceleration ramps the braking curve cannot stop the reference cleanly. So the acceleration is continuous, the velocity
   C1 and the reference never asks for more than the limits.
5. Velocity and position integrate the (linear-in-time) acceleration exactly; the reference position
   never goes below the ground (``z_ned <= 0``). A position target on the ground is aimed 0.1 m below
   it, so the reference reaches the ground (and is clamped there) in finite time: that is a landing.

Yaw follows the same kind of braking profile toward a yaw target (gain 2 /s, deceleration
``0.9 max_yaw_accel``), or a given rate, clamped to ``max_yaw_rate`` and slewed at ``max_yaw_accel``.
"""

from __future__ import annotations

import math

import numpy as np

from sim.dynamics.jitcache import kernel
from sim.vehicle import FloatArray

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
S_JERK = 27  # reference jerk_ned_mps3 (3), for the attitude-rate feed-forward
S_YAW_ACC = 30  # reference yaw_accel_radps2, for the yaw-moment feed-forward
N_S = 31

# ---- limits vector layout (float64[N_L]) ----
L_VXY = 0  # max_speed_xy_mps
L_VUP = 1  # max_speed_up_mps
L_VDN = 2  # max_speed_down_mps
L_AXY = 3  # max_accel_xy_mps2
L_AZ = 4  # max_accel_z_mps2
L_YAW_RATE = 5  # max_yaw_rate_radps
L_KXY = 6  # shaper_kpos_xy_per_s
L_KZ = 7  # shaper_kpos_z_per_s
L_KVEL = 8  # shaper_kvel_per_s
L_JXY = 9  # max_jerk_xy_mps3
L_JZ = 10  # max_jerk_z_mps3
L_YAW_ACC = 11  # max_yaw_accel_radps2
N_L = 12

YAW_GAIN_PER_S = 2.0
YAW_JERK_RADPS3 = 30.0
GROUND_TARGET_SINK_M = 0.1
JERK_MIN_PER_S = 2.0  # effective jerk >= 2 x max accel (per s)
STOP_ACCEL_FRACTION = 0.9


@kernel
def wrap_pi(a: float) -> float:
    """Wrap an angle (rad) to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@kernel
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


@kernel
def brake_profile(err_m: float, k_per_s: float, accel_mps2: float, jerk_mps3: float, dt_s: float) -> float:
    """Speed (m/s, >= 0) toward a target ``err_m >= 0`` away from which a stop is still possible.

    ``min(k e, v_b)`` with ``v_b`` solving ``v^2 / 2a + v a / 2j = e`` (the distance of a stop at
    deceleration ``accel_mps2`` whose deceleration ramps in at ``jerk_mps3``), never more than ``e / dt``.
    """
    if err_m <= 0.0:
        return 0.0
    b = accel_mps2 * accel_mps2 / jerk_mps3
    v_b = 0.5 * (-b + math.sqrt(b * b + 8.0 * accel_mps2 * err_m))
    return min(k_per_s * err_m, v_b, err_m / dt_s)


@kernel
def lookahead_profile(
    err_m: float,
    closing_mps: float,
    closing_accel_mps2: float,
    k_per_s: float,
    accel_mps2: float,
    jerk_mps3: float,
    dt_s: float,
) -> float:
    """:func:`brake_profile` corrected for an acceleration still pointing at the target.

    Ramping a closing acceleration ``a_c > 0`` down to zero at ``jerk_mps3`` takes ``t = a_c / j``, covers
    ``v t + a_c t^2 / 3`` more metres and adds ``a_c^2 / 2j`` m/s; the profile is evaluated at the error
    left after that ramp, minus that speed gain (m/s, >= 0).
    """
    if closing_accel_mps2 <= 0.0:
        return brake_profile(err_m, k_per_s, accel_mps2, jerk_mps3, dt_s)
    t0 = closing_accel_mps2 / jerk_mps3
    e_eff = err_m - (max(closing_mps, 0.0) * t0 + closing_accel_mps2 * t0 * t0 / 3.0)
    v = brake_profile(e_eff, k_per_s, accel_mps2, jerk_mps3, dt_s) - 0.5 * closing_accel_mps2 * t0
    return min(max(v, 0.0), brake_profile(err_m, k_per_s, accel_mps2, jerk_mps3, dt_s))


@kernel
def brake_slope(err_m: float, k_per_s: float, accel_mps2: float, jerk_mps3: float, dt_s: float) -> float:
    """Derivative d v / d e (1/s) of :func:`brake_profile` at ``err_m`` (the branch that is active)."""
    if err_m <= 0.0:
        return 0.0
    b = accel_mps2 * accel_mps2 / jerk_mps3
    v_b = 0.5 * (-b + math.sqrt(b * b + 8.0 * accel_mps2 * err_m))
    v_l = k_per_s * err_m
    if err_m / dt_s <= min(v_l, v_b):
        return 1.0 / dt_s
    if v_l <= v_b:
        return k_per_s
    return 2.0 * accel_mps2 / (2.0 * v_b + b)


@kernel
def shaper_reset(s: FloatArray, pos_ned_m: FloatArray, yaw_rad: float, keep_target: bool) -> None:
    """Put the reference at rest at ``pos_ned_m`` (m) / ``yaw_rad`` (rad).

    Without ``keep_target`` the target also becomes "hold here".
    """
    for i in range(3):
        s[S_POS + i] = pos_ned_m[i]
        s[S_VEL + i] = 0.0
        s[S_ACC + i] = 0.0
        s[S_JERK + i] = 0.0
    if s[S_POS + 2] > 0.0:
        s[S_POS + 2] = 0.0
    s[S_YAW] = yaw_rad
    s[S_YAW_RATE] = 0.0
    s[S_YAW_ACC] = 0.0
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


@kernel
def shaper_step(s: FloatArray, lim: FloatArray, dt_s: float, l0: int = 0) -> None:
    """Advance the shaped reference in ``s`` (layout ``S_*/T_*/F_*``) by one tick ``dt_s`` (s).

    ``lim`` holds the limits (layout ``L_*``; m/s, m/s^2, rad/s, 1/s) from index ``l0`` on: 0 for a
    vector of its own; the quadrotor controller passes its one block as both ``s`` and ``lim``.
    """
    has_pos = s[F_POS] > 0.5
    has_vel = s[F_VEL] > 0.5
    has_acc = s[F_ACC] > 0.5
    # effective jerk limits: an acceleration ramp never takes longer than 1 / JERK_MIN_PER_S
    jxy = max(lim[l0 + L_JXY], JERK_MIN_PER_S * lim[l0 + L_AXY])
    jz = max(lim[l0 + L_JZ], JERK_MIN_PER_S * lim[l0 + L_AZ])

    # 1. moving targets
    # acceleration feed-forward while the (integrated) velocity target is inside the limits
    ffa_n = 0.0
    ffa_e = 0.0
    ffa_d = 0.0
    if has_acc and (has_vel or not has_pos):
        for i in range(3):
            s[T_VEL + i] += s[T_ACC + i] * dt_s
        tn = s[T_VEL]
        te = s[T_VEL + 1]
        txy = math.sqrt(tn * tn + te * te)
        if txy > lim[l0 + L_VXY]:
            s[T_VEL] *= lim[l0 + L_VXY] / txy
            s[T_VEL + 1] *= lim[l0 + L_VXY] / txy
        else:
            ffa_n = s[T_ACC]
            ffa_e = s[T_ACC + 1]
        if s[T_VEL + 2] < -lim[l0 + L_VUP]:
            s[T_VEL + 2] = -lim[l0 + L_VUP]
        elif s[T_VEL + 2] > lim[l0 + L_VDN]:
            s[T_VEL + 2] = lim[l0 + L_VDN]
        else:
            ffa_d = s[T_ACC + 2]
    if has_vel and has_pos:
        for i in range(3):
            s[T_POS + i] += s[T_VEL + i] * dt_s
        if s[T_POS + 2] > 0.0:
            s[T_POS + 2] = 0.0

    # 2. desired velocity
    vd_n = 0.0
    vd_e = 0.0
    vd_d = 0.0
    if has_vel or (has_acc and not has_pos):
        vd_n = s[T_VEL]
        vd_e = s[T_VEL + 1]
        vd_d = s[T_VEL + 2]
    # feed-forward of the profile's own rate of change, d/dt f(e) = -f'(e) (v_r . u): the velocity loop
    # then follows the braking curve without lagging behind it
    aff_n = ffa_n
    aff_e = ffa_e
    aff_d = ffa_d
    if has_pos:
        en = s[T_POS] - s[S_POS]
        ee = s[T_POS + 1] - s[S_POS + 1]
        ed = s[T_POS + 2] - s[S_POS + 2]
        if s[T_POS + 2] >= 0.0:
            ed += GROUND_TARGET_SINK_M  # reach a target on the ground in finite time (then clamped)
        dist = math.sqrt(en * en + ee * ee)
        if dist > 0.0:
            a_s = STOP_ACCEL_FRACTION * lim[l0 + L_AXY]
            un = en / dist
            ue = ee / dist
            # closing speed relative to a moving target (the velocity feed-forward)
            closing = (s[S_VEL] - vd_n) * un + (s[S_VEL + 1] - vd_e) * ue
            sp = lookahead_profile(
                dist,
                closing,
                s[S_ACC] * un + s[S_ACC + 1] * ue,
                lim[l0 + L_KXY],
                a_s,
                jxy,
                dt_s,
            )
            vd_n += sp * un
            vd_e += sp * ue
            if sp < lim[l0 + L_VXY]:
                slope = brake_slope(dist, lim[l0 + L_KXY], a_s, jxy, dt_s)
                aff_n += -slope * closing * un
                aff_e += -slope * closing * ue
        a_sz = STOP_ACCEL_FRACTION * lim[l0 + L_AZ]
        vff_d = vd_d
        sgn = 1.0 if ed > 0.0 else -1.0
        spz = lookahead_profile(
            abs(ed), sgn * (s[S_VEL + 2] - vff_d), sgn * s[S_ACC + 2], lim[l0 + L_KZ], a_sz, jz, dt_s
        )
        vd_d += sgn * spz
        if spz < (lim[l0 + L_VDN] if ed > 0.0 else lim[l0 + L_VUP]):
            aff_d += -brake_slope(abs(ed), lim[l0 + L_KZ], a_sz, jz, dt_s) * (s[S_VEL + 2] - vff_d)

    # 3. speed limits
    vxy_max = lim[l0 + L_VXY]
    sxy = math.sqrt(vd_n * vd_n + vd_e * vd_e)
    if sxy > vxy_max:
        vd_n *= vxy_max / sxy
        vd_e *= vxy_max / sxy
    vd_d = max(-lim[l0 + L_VUP], min(lim[l0 + L_VDN], vd_d))

    # 4. desired acceleration (braking profile on the velocity error), then the jerk limit
    kv = lim[l0 + L_KVEL]
    dvn = vd_n - s[S_VEL]
    dve = vd_e - s[S_VEL + 1]
    dvd = vd_d - s[S_VEL + 2]
    dxy = math.sqrt(dvn * dvn + dve * dve)
    adn = aff_n
    ade = aff_e
    if dxy > 0.0:
        am = sqrt_profile(dxy, kv, STOP_ACCEL_FRACTION * jxy, dt_s)
        adn += am * dvn / dxy
        ade += am * dve / dxy
    axy = math.sqrt(adn * adn + ade * ade)
    if axy > lim[l0 + L_AXY]:
        adn *= lim[l0 + L_AXY] / axy
        ade *= lim[l0 + L_AXY] / axy
    amz = sqrt_profile(abs(dvd), kv, STOP_ACCEL_FRACTION * jz, dt_s)
    add = aff_d + (amz if dvd > 0.0 else -amz)
    add = max(-lim[l0 + L_AZ], min(lim[l0 + L_AZ], add))
    a0n = s[S_ACC]
    a0e = s[S_ACC + 1]
    a0d = s[S_ACC + 2]
    dan = adn - a0n
    dae = ade - a0e
    dad = add - a0d
    daxy = math.sqrt(dan * dan + dae * dae)
    jmax = jxy * dt_s
    if daxy > jmax:
        dan *= jmax / daxy
        dae *= jmax / daxy
    jzmax = jz * dt_s
    dad = max(-jzmax, min(jzmax, dad))
    a1n = a0n + dan
    a1e = a0e + dae
    a1d = a0d + dad

    # 5. integrate (acceleration linear over the tick)
    h = dt_s
    h2 = dt_s * dt_s / 6.0
    s[S_POS] += s[S_VEL] * h + (2.0 * a0n + a1n) * h2
    s[S_POS + 1] += s[S_VEL + 1] * h + (2.0 * a0e + a1e) * h2
    s[S_POS + 2] += s[S_VEL + 2] * h + (2.0 * a0d + a1d) * h2
    s[S_VEL] += 0.5 * (a0n + a1n) * h
    s[S_VEL + 1] += 0.5 * (a0e + a1e) * h
    s[S_VEL + 2] += 0.5 * (a0d + a1d) * h
    s[S_ACC] = a1n
    s[S_ACC + 1] = a1e
    s[S_ACC + 2] = a1d
    s[S_JERK] = dan / dt_s
    s[S_JERK + 1] = dae / dt_s
    s[S_JERK + 2] = dad / dt_s
    if s[S_POS + 2] >= 0.0 and s[S_VEL + 2] >= 0.0:
        # on the ground: the reference comes to rest there
        s[S_POS + 2] = 0.0
        s[S_VEL + 2] = 0.0
        s[S_ACC + 2] = 0.0
        s[S_JERK + 2] = 0.0

    # yaw: braking profile toward the yaw target, rate and yaw-acceleration limited
    ymax = lim[l0 + L_YAW_RATE]
    yacc = lim[l0 + L_YAW_ACC]
    rate_des = 0.0
    if s[F_YAW] > 0.5:
        if s[F_YAW_RATE] > 0.5:
            s[T_YAW] = wrap_pi(s[T_YAW] + s[T_YAW_RATE] * dt_s)
            rate_des = s[T_YAW_RATE]
        err = wrap_pi(s[T_YAW] - s[S_YAW])
        yv = sqrt_profile(abs(err), YAW_GAIN_PER_S, STOP_ACCEL_FRACTION * yacc, dt_s)
        rate_des += yv if err > 0.0 else -yv
    elif s[F_YAW_RATE] > 0.5:
        rate_des = s[T_YAW_RATE]
    rate_des = max(-ymax, min(ymax, rate_des))
    # yaw acceleration: braking profile on the rate error, then the yaw-jerk limit (the rotors' lag makes
    # yaw-acceleration steps overshoot the rate limit)
    r0 = s[S_YAW_RATE]
    y0 = s[S_YAW_ACC]
    der = rate_des - r0
    ya = min(sqrt_profile(abs(der), lim[l0 + L_KVEL], STOP_ACCEL_FRACTION * YAW_JERK_RADPS3, dt_s), yacc)
    ya_des = ya if der > 0.0 else -ya
    y1 = y0 + max(-YAW_JERK_RADPS3 * dt_s, min(YAW_JERK_RADPS3 * dt_s, ya_des - y0))
    r1 = r0 + 0.5 * (y0 + y1) * dt_s
    s[S_YAW_RATE] = r1
    s[S_YAW_ACC] = y1
    s[S_YAW] = wrap_pi(s[S_YAW] + r0 * dt_s + (2.0 * y0 + y1) * dt_s * dt_s / 6.0)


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
    shaper_kvel_per_s: float,
    max_jerk_xy_mps3: float,
    max_jerk_z_mps3: float,
    max_yaw_accel_radps2: float,
) -> FloatArray:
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
    lim[L_KVEL] = shaper_kvel_per_s
    lim[L_JXY] = max_jerk_xy_mps3
    lim[L_JZ] = max_jerk_z_mps3
    lim[L_YAW_ACC] = max_yaw_accel_radps2
    return lim
