"""Quadrotor rigid-body dynamics: 6-DOF, local NED / body FRD, four rotors in X layout.

Numba kernels on flat float64 arrays; the readable edges are :class:`~sim.dynamics.airframe.QuadAirframe`
and :func:`quad_param_vector`. Model (docs/sim-physics.md):

- translation: ``m dv/dt = R (0, 0, -sum T_i) + m g e3 - R C_lin R^T (v - w)`` (linear body drag
  ``C_lin`` on the air-relative velocity; wind ``w`` = ``p[P_WIND:P_WIND+3]``, NED, 0 unless set),
- rotation: ``J dw/dt = M - w x J w - c_rot w``; ``dq/dt = q (x) (0, w) / 2`` (scalar-first quaternion
  rotating body FRD into NED, renormalised after every step),
- rotors: ``T_i = k_f w_i^2``, reaction torque ``+-k_m w_i^2``, first-order speed lag
  ``dw_i/dt = (w_cmd_i - w_i) / tau`` with ``w_cmd`` clamped to ``[w_min, w_max]`` (armed) or 0 (disarmed),
- ground contact at ``z_ned = 0`` applied after each integration step (:func:`ground_contact`).

Rotor numbering (PX4 quad X): 0 front-right CCW, 1 back-left CCW, 2 front-left CW, 3 back-right CW.
"""

from __future__ import annotations

import math

import numpy as np

from sim.dynamics.airframe import GRAVITY_MPS2, QuadAirframe
from sim.dynamics.jitcache import kernel
from sim.rotation import quat_from_yaw, rot_from_quat, yaw_from_quat
from sim.vehicle import VehicleState

# ---- state vector layout (float64[N_X]) ----
X_POS = 0  # pos_ned_m (3)
X_VEL = 3  # vel_ned_mps (3)
X_QUAT = 6  # quat_wxyz, body FRD -> NED (4)
X_OMEGA = 10  # omega_frd_radps (3)
X_ROTOR = 13  # rotor speeds, rad/s (4)
X_CHARGE = 17  # battery charge drawn, coulomb (integrated outside RK4)
N_X = 18
N_X_RK = 17  # the part integrated by RK4

# ---- parameter vector layout (float64[N_P]) ----
P_MASS = 0
P_G = 1
P_JXX = 2
P_JYY = 3
P_JZZ = 4
P_KF = 5
P_KM = 6
P_ARM_D = 7  # |x| = |y| of each rotor axis, m (arm_length / sqrt 2)
P_TAU_MOTOR = 8
P_W_MIN = 9
P_W_MAX = 10
P_DRAG_XY = 11
P_DRAG_Z = 12
P_DRAG_ROT = 13
P_MIX_INV = 14  # 16 entries: row-major inverse allocation, [w_i^2] = Minv @ [f, Mx, My, Mz]
P_BATT_FULL = 30
P_BATT_EMPTY = 31
P_BATT_CAP_C = 32  # capacity in coulomb
P_BATT_R = 33
P_ETA = 34
P_WIND = 35  # wind_ned_mps (3): air velocity over the ground, enters the body drag only (0 = calm)
N_P = 38

# rotor axis positions in units of the arm offset d (body FRD x, y), and spin sign (+1 CCW seen from above)
_ROTOR_X = (1.0, -1.0, 1.0, -1.0)
_ROTOR_Y = (1.0, -1.0, -1.0, 1.0)
_ROTOR_SPIN = (1.0, 1.0, -1.0, -1.0)


def allocation_matrix(af: QuadAirframe) -> np.ndarray:
    """The 4x4 matrix mapping squared rotor speeds (rad^2/s^2) to [thrust N, Mx, My, Mz N m] (body FRD).

    Rotor ``i`` at ``(x_i, y_i, 0)`` pushing ``-T_i`` along body z gives ``Mx = -y_i T_i``, ``My = x_i T_i``;
    a CCW rotor's reaction torque is a positive (nose-right) yaw moment ``k_m w_i^2``.
    """
    d = af.arm_length_m / math.sqrt(2.0)
    kf = af.thrust_coeff_n_per_radps2
    km = af.drag_torque_coeff_nm_per_radps2
    a = np.zeros((4, 4))
    for i in range(4):
        a[0, i] = kf
        a[1, i] = -_ROTOR_Y[i] * d * kf
        a[2, i] = _ROTOR_X[i] * d * kf
        a[3, i] = _ROTOR_SPIN[i] * km
    return a


def quad_param_vector(af: QuadAirframe) -> np.ndarray:
    """Pack an airframe into the flat float64 parameter vector the kernels read (layout ``P_*``)."""
    p = np.zeros(N_P)
    p[P_MASS] = af.mass_kg
    p[P_G] = GRAVITY_MPS2
    p[P_JXX] = af.inertia_xx_kgm2
    p[P_JYY] = af.inertia_yy_kgm2
    p[P_JZZ] = af.inertia_zz_kgm2
    p[P_KF] = af.thrust_coeff_n_per_radps2
    p[P_KM] = af.drag_torque_coeff_nm_per_radps2
    p[P_ARM_D] = af.arm_length_m / math.sqrt(2.0)
    p[P_TAU_MOTOR] = af.motor_time_constant_s
    p[P_W_MIN] = af.rotor_speed_min_radps
    p[P_W_MAX] = af.rotor_speed_max_radps
    p[P_DRAG_XY] = af.drag_xy_ns_per_m
    p[P_DRAG_Z] = af.drag_z_ns_per_m
    p[P_DRAG_ROT] = af.drag_rot_nm_per_radps
    a = allocation_matrix(af)
    if af.drag_torque_coeff_nm_per_radps2 == 0.0:
        a[3, :] = _ROTOR_SPIN  # no yaw authority: keep the matrix invertible, yaw moment is then ignored
    p[P_MIX_INV : P_MIX_INV + 16] = np.linalg.inv(a).ravel()
    p[P_BATT_FULL] = af.battery_full_v
    p[P_BATT_EMPTY] = af.battery_empty_v
    p[P_BATT_CAP_C] = af.battery_capacity_mah * 3.6
    p[P_BATT_R] = af.battery_resistance_ohm
    p[P_ETA] = af.propulsion_efficiency
    return p


def initial_state(pos_ned_m: np.ndarray, yaw_rad: float) -> np.ndarray:
    """A state vector at rest at ``pos_ned_m`` (m, NED) with heading ``yaw_rad`` (rad), rotors stopped."""
    x = np.zeros(N_X)
    x[X_POS : X_POS + 3] = pos_ned_m
    x[X_QUAT : X_QUAT + 4] = quat_from_yaw(yaw_rad)
    return x


@kernel
def quad_deriv(x: np.ndarray, w_cmd: np.ndarray, p: np.ndarray, dx: np.ndarray) -> None:
    """Time derivative of the first ``N_X_RK`` state entries, written into ``dx``.

    ``x``: state (layout ``X_*``); ``w_cmd``: commanded rotor speeds (rad/s, already clamped), held over
    the step; ``p``: parameters (layout ``P_*``). Units: m, m/s, rad/s, SI throughout.
    """
    qw = x[6]
    qx = x[7]
    qy = x[8]
    qz = x[9]
    wx = x[10]
    wy = x[11]
    wz = x[12]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot_from_quat(qw, qx, qy, qz)  # body FRD -> NED

    kf = p[P_KF]
    km = p[P_KM]
    d = p[P_ARM_D]
    s0 = x[13] * x[13]
    s1 = x[14] * x[14]
    s2 = x[15] * x[15]
    s3 = x[16] * x[16]
    thrust = kf * (s0 + s1 + s2 + s3)
    mx = d * kf * (-s0 + s1 + s2 - s3)
    my = d * kf * (s0 - s1 + s2 - s3)
    mz = km * (s0 + s1 - s2 - s3)

    # linear body drag on the air-relative velocity (v - wind)
    vn = x[3]
    ve = x[4]
    vd = x[5]
    an = vn - p[P_WIND]
    ae = ve - p[P_WIND + 1]
    ad = vd - p[P_WIND + 2]
    vbx = r00 * an + r10 * ae + r20 * ad
    vby = r01 * an + r11 * ae + r21 * ad
    vbz = r02 * an + r12 * ae + r22 * ad
    fbx = -p[P_DRAG_XY] * vbx
    fby = -p[P_DRAG_XY] * vby
    fbz = -p[P_DRAG_Z] * vbz - thrust
    m = p[P_MASS]
    dx[0] = vn
    dx[1] = ve
    dx[2] = vd
    dx[3] = (r00 * fbx + r01 * fby + r02 * fbz) / m
    dx[4] = (r10 * fbx + r11 * fby + r12 * fbz) / m
    dx[5] = (r20 * fbx + r21 * fby + r22 * fbz) / m + p[P_G]

    # quaternion kinematics q_dot = 0.5 q (x) (0, w)
    dx[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    dx[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    dx[8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    dx[9] = 0.5 * (qw * wz + qx * wy - qy * wx)

    # Euler's equations, diagonal inertia
    jxx = p[P_JXX]
    jyy = p[P_JYY]
    jzz = p[P_JZZ]
    cr = p[P_DRAG_ROT]
    dx[10] = (mx - cr * wx - (jzz - jyy) * wy * wz) / jxx
    dx[11] = (my - cr * wy - (jxx - jzz) * wz * wx) / jyy
    dx[12] = (mz - cr * wz - (jyy - jxx) * wx * wy) / jzz

    tau = p[P_TAU_MOTOR]
    for i in range(4):
        dx[13 + i] = (w_cmd[i] - x[13 + i]) / tau


@kernel
def rk4_step(
    x: np.ndarray,
    w_cmd: np.ndarray,
    p: np.ndarray,
    dt_s: float,
    k1: np.ndarray,
    k2: np.ndarray,
    k3: np.ndarray,
    k4: np.ndarray,
    tmp: np.ndarray,
) -> None:
    """Advance ``x`` in place by one classical RK4 step of ``dt_s`` (s); ``k1..k4, tmp`` are scratch (N_X)."""
    quad_deriv(x, w_cmd, p, k1)
    for i in range(N_X_RK):
        tmp[i] = x[i] + 0.5 * dt_s * k1[i]
    quad_deriv(tmp, w_cmd, p, k2)
    for i in range(N_X_RK):
        tmp[i] = x[i] + 0.5 * dt_s * k2[i]
    quad_deriv(tmp, w_cmd, p, k3)
    for i in range(N_X_RK):
        tmp[i] = x[i] + dt_s * k3[i]
    quad_deriv(tmp, w_cmd, p, k4)
    h6 = dt_s / 6.0
    for i in range(N_X_RK):
        x[i] += h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    n = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    for i in range(6, 10):
        x[i] /= n


@kernel
def ground_contact(x: np.ndarray) -> bool:
    """Apply the ground-contact rule in place; return True when the vehicle rests on the ground.

    Rule (after each integration step): if ``z_ned >= 0`` the vehicle touches the ground plane. Position is
    clamped to ``z = 0`` and downward velocity is removed (no sinking, no bounce: a perfectly plastic
    impact). Friction is "sticking": the contact also zeroes horizontal velocity and body rates and levels
    roll and pitch, keeping yaw. A vehicle whose thrust exceeds its weight integrates to ``z < 0`` in the
    next step and lifts off; one with less thrust ends every step back on this rule, i.e. it sits.
    """
    if x[2] < 0.0:
        return False
    x[2] = 0.0
    x[3] = 0.0
    x[4] = 0.0
    if x[5] > 0.0:
        x[5] = 0.0
    x[6], x[7], x[8], x[9] = quat_from_yaw(yaw_from_quat(x[6], x[7], x[8], x[9]))
    x[10] = 0.0
    x[11] = 0.0
    x[12] = 0.0
    return True


@kernel
def battery_update(x: np.ndarray, p: np.ndarray, dt_s: float) -> float:
    """Integrate drawn charge over ``dt_s`` (s) and return the terminal voltage (V).

    Shaft power ``sum k_m w_i^3`` over ``propulsion_efficiency`` is drawn from an open-circuit voltage linear
    in state of charge, with a series resistance. The voltage floors at 0 once the capacity is used up.
    """
    shaft_w = 0.0
    for i in range(4):
        w = x[13 + i]
        shaft_w += p[P_KM] * w * w * abs(w)
    frac = x[X_CHARGE] / p[P_BATT_CAP_C]
    v_oc = p[P_BATT_FULL] - (p[P_BATT_FULL] - p[P_BATT_EMPTY]) * frac
    if v_oc < 0.0:
        v_oc = 0.0
    power = shaft_w / p[P_ETA]
    # terminal voltage V = v_oc - R I with I = P / V  ->  R I^2 - v_oc I + P = 0 (smaller root)
    r = p[P_BATT_R]
    if r > 0.0:
        disc = v_oc * v_oc - 4.0 * r * power
        current = (v_oc - math.sqrt(disc)) / (2.0 * r) if disc > 0.0 else v_oc / (2.0 * r)
    else:
        current = power / v_oc if v_oc > 0.0 else 0.0
    x[X_CHARGE] += current * dt_s
    return v_oc - r * current


def quad_vehicle_state(
    t_s: float,
    x: np.ndarray,
    p: np.ndarray,
    *,
    acc_ned_mps2: np.ndarray,
    on_ground: bool,
    armed: bool,
    battery_v: float,
) -> VehicleState:
    """The :class:`~sim.vehicle.VehicleState` of a quadrotor state vector ``x`` (copies; SI units).

    One place for every quadrotor backend (native, JSBSim): ``extra`` carries the collective thrust (N), the
    four rotor speeds (rad/s), the battery voltage (V) and the charge drawn (mAh).
    """
    rot = x[X_ROTOR : X_ROTOR + 4]
    extra = {
        "thrust_n": float(p[P_KF] * np.dot(rot, rot)),
        "rotor0_radps": float(rot[0]),
        "rotor1_radps": float(rot[1]),
        "rotor2_radps": float(rot[2]),
        "rotor3_radps": float(rot[3]),
        "battery_v": float(battery_v),
        "battery_used_mah": float(x[X_CHARGE] / 3.6),
    }
    return VehicleState(
        t_s=t_s,
        pos_ned_m=x[0:3].copy(),
        vel_ned_mps=x[3:6].copy(),
        acc_ned_mps2=np.array(acc_ned_mps2, dtype=np.float64),
        quat_wxyz=x[6:10].copy(),
        omega_frd_radps=x[10:13].copy(),
        on_ground=bool(on_ground),
        armed=armed,
        extra=extra,
    )
