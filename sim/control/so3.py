"""Geometric tracking controller on SO(3) and the rotor mixer.

Lee, Leok & McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)", CDC 2010 (written in
NED, as there), with Mellinger & Kumar 2011's yaw handling. With ``e_p = p - p_r``, ``e_v = v - v_r``:

- ``A = -K_p e_p - K_v e_v - m g e3 + m a_r + C v_r`` (desired force, NED; ``e3`` points down; ``C v_r``
  cancels the linear drag at the reference velocity, small-tilt approximation), tilt-limited,
- ``b3_d = -A / |A|``, collective thrust ``f = -A . R e3`` (>= 0),
- ``b1_c = (cos psi_r, sin psi_r, 0)``, ``b2_d = b3_d x b1_c / |.|``, ``b1_d = b2_d x b3_d``,
  ``R_d = [b1_d b2_d b3_d]``,
- ``e_R = (R_d^T R - R^T R_d)^vee / 2``, ``e_W = W - R^T w_d`` with the desired angular velocity
  ``w_d = (m/f)(j . b2_d) b1_d - (m/f)(j . b1_d) b2_d + psi_r' e3`` from the reference jerk ``j``
  (Mellinger & Kumar's ``h_omega``) and yaw rate; angular-acceleration feed-forward is neglected,
- ``M = -K_R e_R - K_W e_W + W x J W + (0, 0, J_zz psi_r'')`` (yaw-acceleration feed-forward).

The mixer inverts the allocation matrix (``[w_i^2] = A^-1 [f, M]``); if a rotor would leave
``[w_min, w_max]`` the yaw moment is scaled down first, then each rotor is clamped.
"""

from __future__ import annotations

import math

import numpy as np

from sim.control.position import S_ACC, S_JERK, S_POS, S_VEL, S_YAW, S_YAW_ACC, S_YAW_RATE
from sim.dynamics.jitcache import kernel
from sim.dynamics.quadrotor import (
    P_DRAG_XY,
    P_DRAG_Z,
    P_G,
    P_JXX,
    P_JYY,
    P_JZZ,
    P_MASS,
    P_MIX_INV,
    P_W_MAX,
    P_W_MIN,
)
from sim.rotation import rot_from_quat
from sim.vehicle import FloatArray

# ---- gain vector layout (float64[N_G]) ----
G_KP_XY = 0  # N/m
G_KP_Z = 1
G_KV_XY = 2  # N s/m
G_KV_Z = 3
G_KR_XY = 4  # N m/rad
G_KR_Z = 5
G_KW_XY = 6  # N m s/rad
G_KW_Z = 7
G_TAN_TILT = 8  # tan(max tilt)
N_G = 9


def gains_vector(
    *,
    kp_xy_n_per_m: float,
    kp_z_n_per_m: float,
    kv_xy_ns_per_m: float,
    kv_z_ns_per_m: float,
    kr_xy_nm_per_rad: float,
    kr_z_nm_per_rad: float,
    kw_xy_nms_per_rad: float,
    kw_z_nms_per_rad: float,
    max_tilt_deg: float,
) -> FloatArray:
    """Pack the SO(3) controller gains (units in the names) into the float64 vector the kernel reads."""
    g = np.zeros(N_G)
    g[G_KP_XY] = kp_xy_n_per_m
    g[G_KP_Z] = kp_z_n_per_m
    g[G_KV_XY] = kv_xy_ns_per_m
    g[G_KV_Z] = kv_z_ns_per_m
    g[G_KR_XY] = kr_xy_nm_per_rad
    g[G_KR_Z] = kr_z_nm_per_rad
    g[G_KW_XY] = kw_xy_nms_per_rad
    g[G_KW_Z] = kw_z_nms_per_rad
    g[G_TAN_TILT] = math.tan(math.radians(max_tilt_deg))
    return g


@kernel
def so3_control(
    x: FloatArray,
    s: FloatArray,
    g: FloatArray,
    p: FloatArray,
    fm: FloatArray,
    g0: int = 0,
    p0: int = 0,
    f0: int = 0,
) -> None:
    """Collective thrust (N) and body FRD moments (N m) into ``fm[0:4]`` tracking the reference in ``s``.

    ``x``: quadrotor state (``sim.dynamics.quadrotor`` layout); ``s``: shaper state (reference
    pos_ned_m, vel_ned_mps, acc_ned_mps2, yaw_rad, yaw_rate_radps); ``g``: gains; ``p``: airframe.
    ``g``, ``p`` and ``fm`` start at the offsets ``g0``, ``p0``, ``f0`` (0 for vectors of their own; the
    quadrotor controller passes its one block, so that no array views are made per tick).
    """
    m = p[p0 + P_MASS]
    ax = -g[g0 + G_KP_XY] * (x[0] - s[S_POS]) - g[g0 + G_KV_XY] * (x[3] - s[S_VEL]) + m * s[S_ACC]
    ay = -g[g0 + G_KP_XY] * (x[1] - s[S_POS + 1]) - g[g0 + G_KV_XY] * (x[4] - s[S_VEL + 1]) + m * s[S_ACC + 1]
    az = -g[g0 + G_KP_Z] * (x[2] - s[S_POS + 2]) - g[g0 + G_KV_Z] * (x[5] - s[S_VEL + 2]) + m * s[S_ACC + 2]
    # drag feed-forward (small-tilt approximation of the body drag at the reference velocity)
    ax += p[p0 + P_DRAG_XY] * s[S_VEL]
    ay += p[p0 + P_DRAG_XY] * s[S_VEL + 1]
    az += p[p0 + P_DRAG_Z] * s[S_VEL + 2]
    az -= m * p[p0 + P_G]
    # keep the desired force pointing up, and within the tilt limit
    az_max = -0.1 * m * p[p0 + P_G]
    if az > az_max:
        az = az_max
    h = math.sqrt(ax * ax + ay * ay)
    h_max = g[g0 + G_TAN_TILT] * (-az)
    if h > h_max:
        ax *= h_max / h
        ay *= h_max / h
    na = math.sqrt(ax * ax + ay * ay + az * az)
    b3x = -ax / na
    b3y = -ay / na
    b3z = -az / na

    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot_from_quat(x[6], x[7], x[8], x[9])

    f = -(ax * r02 + ay * r12 + az * r22)
    fm[f0] = max(f, 0.0)

    yaw = s[S_YAW]
    c1x = math.cos(yaw)
    c1y = math.sin(yaw)
    # b2d = b3d x b1c, with b1c = (c1x, c1y, 0)
    b2x = -b3z * c1y
    b2y = b3z * c1x
    b2z = b3x * c1y - b3y * c1x
    n2 = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
    b2x /= n2
    b2y /= n2
    b2z /= n2
    # b1d = b2d x b3d
    b1x = b2y * b3z - b2z * b3y
    b1y = b2z * b3x - b2x * b3z
    b1z = b2x * b3y - b2y * b3x

    # E = Rd^T R (rows of Rd^T are b1d, b2d, b3d)
    e01 = b1x * r01 + b1y * r11 + b1z * r21
    e02 = b1x * r02 + b1y * r12 + b1z * r22
    e10 = b2x * r00 + b2y * r10 + b2z * r20
    e12 = b2x * r02 + b2y * r12 + b2z * r22
    e20 = b3x * r00 + b3y * r10 + b3z * r20
    e21 = b3x * r01 + b3y * r11 + b3z * r21
    # e_R = 0.5 vee(E - E^T)
    erx = 0.5 * (e21 - e12)
    ery = 0.5 * (e02 - e20)
    erz = 0.5 * (e10 - e01)

    # desired angular velocity (NED): tilt rates from the reference jerk (Mellinger & Kumar's h_omega,
    # d/dt of -f b3 / m = j) plus the yaw rate about the vertical
    wdx = 0.0
    wdy = 0.0
    if fm[f0] > 1e-6:
        jn = s[S_JERK]
        je = s[S_JERK + 1]
        jd = s[S_JERK + 2]
        h = m / fm[f0]
        om1 = h * (jn * b2x + je * b2y + jd * b2z)  # about b1d
        om2 = -h * (jn * b1x + je * b1y + jd * b1z)  # about b2d
        wdx = om1 * b1x + om2 * b2x
        wdy = om1 * b1y + om2 * b2y
        wdz = om1 * b1z + om2 * b2z + s[S_YAW_RATE]
    else:
        wdz = s[S_YAW_RATE]
    wx = x[10]
    wy = x[11]
    wz = x[12]
    # e_W = W - R^T w_d
    ewx = wx - (r00 * wdx + r10 * wdy + r20 * wdz)
    ewy = wy - (r01 * wdx + r11 * wdy + r21 * wdz)
    ewz = wz - (r02 * wdx + r12 * wdy + r22 * wdz)

    jx = p[p0 + P_JXX]
    jy = p[p0 + P_JYY]
    jz = p[p0 + P_JZZ]
    fm[f0 + 1] = -g[g0 + G_KR_XY] * erx - g[g0 + G_KW_XY] * ewx + (wy * jz * wz - wz * jy * wy)
    fm[f0 + 2] = -g[g0 + G_KR_XY] * ery - g[g0 + G_KW_XY] * ewy + (wz * jx * wx - wx * jz * wz)
    fm[f0 + 3] = (
        -g[g0 + G_KR_Z] * erz - g[g0 + G_KW_Z] * ewz + (wx * jy * wy - wy * jx * wx) + jz * s[S_YAW_ACC]
    )


@kernel
def mix(fm: FloatArray, p: FloatArray, w_cmd: FloatArray, f0: int = 0, p0: int = 0, w0: int = 0) -> None:
    """Rotor speed commands (rad/s) into ``w_cmd[0:4]`` for thrust/moments ``fm`` (N, N m), saturated.

    Solves ``[w_i^2] = A^-1 fm``. Yaw has the lowest priority: the yaw moment is scaled down by the
    largest factor in [0, 1] that keeps every rotor inside ``[w_min, w_max]`` (when thrust and roll/pitch
    alone allow it); whatever still leaves the range is clamped per rotor. ``fm``, ``p`` and ``w_cmd``
    start at the offsets ``f0``, ``p0``, ``w0`` (see :func:`so3_control`).
    """
    w2min = p[p0 + P_W_MIN] * p[p0 + P_W_MIN]
    w2max = p[p0 + P_W_MAX] * p[p0 + P_W_MAX]
    lam = 1.0
    for i in range(4):
        o = P_MIX_INV + 4 * i
        base = p[p0 + o] * fm[f0] + p[p0 + o + 1] * fm[f0 + 1] + p[p0 + o + 2] * fm[f0 + 2]
        dyaw = p[p0 + o + 3] * fm[f0 + 3]
        w_cmd[w0 + i] = base
        if base < w2min or base > w2max:
            continue  # this rotor saturates anyway; yaw cannot help
        if base + dyaw > w2max:
            lam = min(lam, (w2max - base) / dyaw)
        elif base + dyaw < w2min:
            lam = min(lam, (w2min - base) / dyaw)
    for i in range(4):
        o = P_MIX_INV + 4 * i
        w2 = w_cmd[w0 + i] + lam * p[p0 + o + 3] * fm[f0 + 3]
        w2 = min(max(w2, w2min), w2max)
        w_cmd[w0 + i] = math.sqrt(w2)
