"""What every quadrotor plant and the quadrotor controller agree on: vector layouts, airframe packing, battery.

- the state vector (layout ``X_*``): home-NED position and velocity, the scalar-first quaternion
  rotating body FRD into NED, body rates, the four rotor speeds and the battery charge drawn. Every
  flight-dynamics backend (a plant) keeps its state in this layout so the one controller can read it;
- the airframe parameter vector (layout ``P_*``, :func:`quad_param_vector`): what the kernels read of a
  :class:`~sim.dynamics.airframe.QuadAirframe`, including the mixer's inverse allocation matrix;
- the rotor geometry (PX4 quad X numbering: 0 front-right CCW, 1 back-left CCW, 2 front-left CW,
  3 back-right CW) and the battery model (:func:`battery_update`), the same on every backend;
- :func:`quad_vehicle_state`, the one builder of a quadrotor's :class:`~sim.vehicle.VehicleState`.

The native rigid-body dynamics are in :mod:`sim.dynamics.native_quad`, JSBSim's in :mod:`sim.jsbsim.backend`.
"""

from __future__ import annotations

import math

import numpy as np

from sim.dynamics.airframe import GRAVITY_MPS2, QuadAirframe
from sim.dynamics.jitcache import kernel
from sim.rotation import quat_from_yaw
from sim.vehicle import FloatArray, VehicleState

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
ROTOR_X = (1.0, -1.0, 1.0, -1.0)
ROTOR_Y = (1.0, -1.0, -1.0, 1.0)
ROTOR_SPIN = (1.0, 1.0, -1.0, -1.0)


def allocation_matrix(af: QuadAirframe) -> FloatArray:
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
        a[1, i] = -ROTOR_Y[i] * d * kf
        a[2, i] = ROTOR_X[i] * d * kf
        a[3, i] = ROTOR_SPIN[i] * km
    return a


def quad_param_vector(af: QuadAirframe) -> FloatArray:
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
        a[3, :] = ROTOR_SPIN  # no yaw authority: keep the matrix invertible, yaw moment is then ignored
    p[P_MIX_INV : P_MIX_INV + 16] = np.linalg.inv(a).ravel()
    p[P_BATT_FULL] = af.battery_full_v
    p[P_BATT_EMPTY] = af.battery_empty_v
    p[P_BATT_CAP_C] = af.battery_capacity_mah * 3.6
    p[P_BATT_R] = af.battery_resistance_ohm
    p[P_ETA] = af.propulsion_efficiency
    return p


def initial_state(pos_ned_m: FloatArray, yaw_rad: float) -> FloatArray:
    """A state vector at rest at ``pos_ned_m`` (m, NED) with heading ``yaw_rad`` (rad), rotors stopped."""
    x = np.zeros(N_X)
    x[X_POS : X_POS + 3] = pos_ned_m
    x[X_QUAT : X_QUAT + 4] = quat_from_yaw(yaw_rad)
    return x


@kernel
def battery_update(x: FloatArray, p: FloatArray, dt_s: float) -> float:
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
    v_term: float = v_oc - r * current
    return v_term


def quad_vehicle_state(
    t_s: float,
    x: FloatArray,
    p: FloatArray,
    *,
    acc_ned_mps2: FloatArray,
    on_ground: bool,
    armed: bool,
    battery_v: float,
) -> VehicleState:
    """The :class:`~sim.vehicle.VehicleState` of a quadrotor state vector ``x`` (copies; SI units).

    One place for every quadrotor backend (native, JSBSim): ``extra`` carries the collective thrust (N), the
    four rotor speeds (rad/s), the battery voltage (V) and the charge drawn (mAh).
    """
    rot = x[X_ROTOR : X_ROTOR + 4]
    w = rot.tolist()
    extra = {
        "thrust_n": float(p[P_KF] * np.dot(rot, rot)),
        "rotor0_radps": w[0],
        "rotor1_radps": w[1],
        "rotor2_radps": w[2],
        "rotor3_radps": w[3],
        "battery_v": float(battery_v),
        "battery_used_mah": float(x[X_CHARGE] / 3.6),
    }
    c = x[0:13].copy()  # one copy, four disjoint views: the state is read every autopilot tick
    return VehicleState(
        t_s=t_s,
        pos_ned_m=c[0:3],
        vel_ned_mps=c[3:6],
        acc_ned_mps2=acc_ned_mps2.copy(),
        quat_wxyz=c[6:10],
        omega_frd_radps=c[10:13],
        on_ground=bool(on_ground),
        armed=armed,
        extra=extra,
    )
