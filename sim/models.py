"""Vehicle models behind :class:`sim.vehicle.VehicleModel`: the quadrotor and the ground rover.

``make_vehicle("quad" | "rover", ...)`` is the entry point. Each model keeps its state, parameters and
controller state in flat float64 arrays and advances them in ONE numba-jitted call per :meth:`step`
(physics at ``physics_hz``, controller and reference shaper every ``round(physics_hz / control_hz)``
physics steps), so the Python overhead is paid once per ``step()`` and not per physics step.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from sim.control.position import (
    F_ACC,
    F_POS,
    F_VEL,
    F_YAW,
    F_YAW_RATE,
    L_AXY,
    L_AZ,
    L_VDN,
    L_VUP,
    L_VXY,
    L_YAW_RATE,
    N_S,
    S_ACC,
    S_JERK,
    S_POS,
    S_VEL,
    S_YAW,
    S_YAW_ACC,
    S_YAW_RATE,
    T_ACC,
    T_POS,
    T_VEL,
    T_YAW,
    T_YAW_RATE,
    limits_vector,
    shaper_reset,
    shaper_step,
)
from sim.control.rover import (
    N_RT,
    RF_POS,
    RF_VEL,
    RF_YAW,
    RF_YAW_RATE,
    RT_POS,
    RT_VEL,
    RT_YAW,
    RT_YAW_RATE,
    rover_control,
)
from sim.control.so3 import gains_vector, mix, so3_control
from sim.dynamics.airframe import (
    AirframeError,
    QuadAirframe,
    RoverAirframe,
    airframe_keys,
    load_quad_airframe,
    load_rover_airframe,
)
from sim.dynamics.jitcache import kernel
from sim.dynamics.quadrotor import (
    N_X,
    P_W_MIN,
    X_CHARGE,
    X_POS,
    X_ROTOR,
    battery_update,
    ground_contact,
    initial_state,
    quad_param_vector,
    quad_vehicle_state,
    rk4_step,
)
from sim.dynamics.rover import (
    N_RP,
    R_ACC_E,
    R_ACC_N,
    R_E,
    R_N,
    R_R,
    R_V,
    R_YAW,
    RP_AMAX,
    RP_ARRIVE,
    RP_K_HEADING,
    RP_K_POS,
    RP_RMAX,
    RP_TAU_YAW,
    RP_VMAX,
    rover_initial_state,
    rover_step,
)
from sim.rotation import quat_wxyz_from_yaw, yaw_from_quat
from sim.vehicle import MotionRef, VehicleState

if TYPE_CHECKING:
    from sim.jsbsim.backend import JSBSimQuadModel
    from sim.wind import WindConfig

__all__ = ["AirframeError", "QuadModel", "RoverModel", "make_vehicle"]

QUAD_PARAMS = (
    "max_speed_xy_mps",
    "max_speed_up_mps",
    "max_speed_down_mps",
    "max_accel_xy_mps2",
    "max_accel_z_mps2",
    "max_yaw_rate_radps",
)
ROVER_PARAMS = ("max_speed_mps", "max_accel_mps2", "max_yaw_rate_radps")
_QUAD_LIMIT_INDEX = {
    "max_speed_xy_mps": L_VXY,
    "max_speed_up_mps": L_VUP,
    "max_speed_down_mps": L_VDN,
    "max_accel_xy_mps2": L_AXY,
    "max_accel_z_mps2": L_AZ,
    "max_yaw_rate_radps": L_YAW_RATE,
}
_ROVER_LIMIT_INDEX = {"max_speed_mps": RP_VMAX, "max_accel_mps2": RP_AMAX, "max_yaw_rate_radps": RP_RMAX}

LAND_PUSH_M = 0.2  # landing: position-error bias below the ground, m

# quad run-output vector: on_ground flag, battery_v, kinematic acceleration (3), landed latch
_O_GROUND = 0
_O_BATT_V = 1
_O_ACC = 2
_O_LANDED = 5
_O_TOUCHED = 6  # ground contact since the last controller tick (carried across step() calls)
_N_O = 7


@kernel
def quad_run(
    n_steps: int,
    dt_s: float,
    ctrl_every: int,
    counter: np.ndarray,
    x: np.ndarray,
    p: np.ndarray,
    g: np.ndarray,
    lim: np.ndarray,
    s: np.ndarray,
    w_cmd: np.ndarray,
    fm: np.ndarray,
    armed: bool,
    work: np.ndarray,
    out: np.ndarray,
) -> None:
    """Advance the quadrotor by ``n_steps`` physics steps of ``dt_s`` (s), controller every ``ctrl_every``.

    All arrays are updated in place: ``counter[0]`` (physics steps since creation, sets the controller
    phase), state ``x``, shaper ``s``, rotor commands ``w_cmd`` (rad/s), thrust/moments ``fm``, outputs
    ``out``. ``work`` is (5, N_X) scratch.
    """
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    ctrl_dt = dt_s * ctrl_every
    on_ground = out[_O_GROUND] > 0.5
    touched = out[_O_TOUCHED] > 0.5  # ground contact in any physics step since the last controller tick
    for _ in range(n_steps):
        if counter[0] % ctrl_every == 0:
            if armed:
                shaper_step(s, lim, ctrl_dt)
                ground_target = s[F_POS] > 0.5 and s[T_POS + 2] >= 0.0
                if touched and (ground_target or s[S_POS + 2] >= 0.0):
                    out[_O_LANDED] = 1.0
                if out[_O_LANDED] > 0.5 and not (ground_target or s[S_POS + 2] >= 0.0):
                    out[_O_LANDED] = 0.0  # a target above the ground: take off again
                if out[_O_LANDED] > 0.5:
                    # land complete: the reference rests where the vehicle sits (ground friction holds
                    # position and heading) and the rotors spool down to idle
                    for i in range(3):
                        s[S_POS + i] = x[i]
                        s[S_VEL + i] = 0.0
                        s[S_ACC + i] = 0.0
                        s[S_JERK + i] = 0.0
                    s[S_POS + 2] = 0.0
                    s[S_YAW] = yaw_from_quat(x[6], x[7], x[8], x[9])
                    s[S_YAW_RATE] = 0.0
                    s[S_YAW_ACC] = 0.0
                    for i in range(4):
                        w_cmd[i] = p[P_W_MIN]
                elif s[S_POS + 2] >= 0.0:
                    # landing: the reference sits on the ground; aim LAND_PUSH_M below it so the vehicle
                    # touches down (at about kp/kv * LAND_PUSH_M m/s) instead of hovering just above
                    s[S_POS + 2] = LAND_PUSH_M
                    so3_control(x, s, g, p, fm)
                    s[S_POS + 2] = 0.0
                    mix(fm, p, w_cmd)
                else:
                    so3_control(x, s, g, p, fm)
                    mix(fm, p, w_cmd)
            else:
                shaper_reset(s, x[0:3], yaw_from_quat(x[6], x[7], x[8], x[9]), True)
                out[_O_LANDED] = 1.0 if on_ground else 0.0
                for i in range(4):
                    w_cmd[i] = 0.0
            touched = False
        counter[0] += 1
        vn = x[3]
        ve = x[4]
        vd = x[5]
        rk4_step(x, w_cmd, p, dt_s, k1, k2, k3, k4, tmp)
        on_ground = ground_contact(x)
        touched = touched or on_ground
        out[_O_BATT_V] = battery_update(x, p, dt_s)
        out[_O_ACC] = (x[3] - vn) / dt_s
        out[_O_ACC + 1] = (x[4] - ve) / dt_s
        out[_O_ACC + 2] = (x[5] - vd) / dt_s
    out[_O_GROUND] = 1.0 if on_ground else 0.0
    out[_O_TOUCHED] = 1.0 if touched else 0.0


@kernel
def rover_run(
    n_steps: int,
    dt_s: float,
    ctrl_every: int,
    counter: np.ndarray,
    x: np.ndarray,
    rp: np.ndarray,
    tgt: np.ndarray,
    cmd: np.ndarray,
    armed: bool,
) -> None:
    """Advance the rover by ``n_steps`` physics steps of ``dt_s`` (s), guidance every ``ctrl_every``."""
    ctrl_dt = dt_s * ctrl_every
    for _ in range(n_steps):
        if counter[0] % ctrl_every == 0:
            if armed:
                rover_control(x, tgt, rp, ctrl_dt, cmd)
            else:
                cmd[0] = 0.0
                cmd[1] = 0.0
        counter[0] += 1
        rover_step(x, cmd[0], cmd[1], rp, dt_s)


def _steps_for(dt_s: float, physics_dt_s: float) -> int:
    n = round(dt_s / physics_dt_s)
    if n < 0 or abs(n * physics_dt_s - dt_s) > 1e-9 * max(1.0, abs(dt_s)):
        raise ValueError(f"step(dt_s={dt_s!r}): not a whole number of physics steps of {physics_dt_s!r} s")
    return int(n)


def _vec3(ref: MotionRef, name: str) -> np.ndarray | None:
    v = getattr(ref, name)
    if v is None:
        return None
    a = np.asarray(v, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"command: MotionRef.{name} = {a!r} is not finite (use None for 'not given')")
    return a


def _check_limit(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"set_param({name!r}, {value!r}): accepted values are finite and > 0")
    return v


class QuadModel:
    """A quadrotor with its SO(3) controller and reference shaper (implements ``VehicleModel``)."""

    kind = "quad"

    def __init__(self, airframe: QuadAirframe, physics_hz: float = 1000.0, seed: int | None = None) -> None:
        """Build a quad from a validated airframe; ``physics_hz`` >= 500 (Hz)."""
        if not (math.isfinite(physics_hz) and 500.0 <= physics_hz <= 100000.0):
            raise ValueError(f"physics_hz = {physics_hz!r}: accepted range [500, 100000] Hz for the quad")
        self.airframe = airframe
        self.seed = seed  # no stochastic elements yet; kept for wind/noise models
        self.physics_dt_s = 1.0 / physics_hz
        self.ctrl_every = max(1, round(physics_hz / airframe.control_hz))
        self._p = quad_param_vector(airframe)
        self._g = gains_vector(
            kp_xy_n_per_m=airframe.kp_xy_n_per_m,
            kp_z_n_per_m=airframe.kp_z_n_per_m,
            kv_xy_ns_per_m=airframe.kv_xy_ns_per_m,
            kv_z_ns_per_m=airframe.kv_z_ns_per_m,
            kr_xy_nm_per_rad=airframe.kr_xy_nm_per_rad,
            kr_z_nm_per_rad=airframe.kr_z_nm_per_rad,
            kw_xy_nms_per_rad=airframe.kw_xy_nms_per_rad,
            kw_z_nms_per_rad=airframe.kw_z_nms_per_rad,
            max_tilt_deg=airframe.max_tilt_deg,
        )
        self._lim = limits_vector(
            max_speed_xy_mps=airframe.max_speed_xy_mps,
            max_speed_up_mps=airframe.max_speed_up_mps,
            max_speed_down_mps=airframe.max_speed_down_mps,
            max_accel_xy_mps2=airframe.max_accel_xy_mps2,
            max_accel_z_mps2=airframe.max_accel_z_mps2,
            max_yaw_rate_radps=airframe.max_yaw_rate_radps,
            shaper_kpos_xy_per_s=airframe.shaper_kpos_xy_per_s,
            shaper_kpos_z_per_s=airframe.shaper_kpos_z_per_s,
            shaper_kvel_per_s=airframe.shaper_kvel_per_s,
            max_jerk_xy_mps3=airframe.max_jerk_xy_mps3,
            max_jerk_z_mps3=airframe.max_jerk_z_mps3,
            max_yaw_accel_radps2=airframe.max_yaw_accel_radps2,
        )
        self._counter = np.zeros(1, dtype=np.int64)
        self._s = np.zeros(N_S)
        self._w_cmd = np.zeros(4)
        self._fm = np.zeros(4)
        self._work = np.zeros((5, N_X))
        self._out = np.zeros(_N_O)
        self._armed = False
        self._x = np.zeros(N_X)
        self.reset(np.zeros(3), 0.0)

    def reset(self, pos_ned_m: np.ndarray, yaw_rad: float = 0.0) -> None:
        """Place the vehicle at rest at ``pos_ned_m`` (m, NED; z <= 0) facing ``yaw_rad`` (rad).

        The reference and target become "hold here"; sim time keeps running. If armed and placed in the
        air, rotors start at hover speed; otherwise they start stopped. The battery is not recharged.
        """
        pos = np.asarray(pos_ned_m, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(pos)) or pos[2] > 0.0:
            raise ValueError(f"reset(pos_ned_m={pos!r}): accepted: finite, z_ned <= 0 (ground at 0)")
        charge = self._x[X_CHARGE]
        self._x = initial_state(pos, float(yaw_rad))
        self._x[X_CHARGE] = charge
        airborne = pos[2] < 0.0
        if self._armed and airborne:
            self._x[X_ROTOR : X_ROTOR + 4] = self.airframe.hover_rotor_speed_radps
        self._w_cmd[:] = self._x[X_ROTOR : X_ROTOR + 4]
        self._out[:] = 0.0
        self._out[_O_GROUND] = 0.0 if airborne else 1.0
        self._out[_O_TOUCHED] = self._out[_O_GROUND]
        self._out[_O_BATT_V] = self.airframe.battery_full_v
        shaper_reset(self._s, self._x[X_POS : X_POS + 3], float(yaw_rad), False)

    @property
    def t_s(self) -> float:
        """Sim time (s): physics steps taken times the physics step."""
        return int(self._counter[0]) * self.physics_dt_s

    @property
    def state(self) -> VehicleState:
        """Ground-truth state at the current sim time (arrays are copies)."""
        return quad_vehicle_state(
            self.t_s,
            self._x,
            self._p,
            acc_ned_mps2=self._out[_O_ACC : _O_ACC + 3],
            on_ground=self._out[_O_GROUND] > 0.5,
            armed=self._armed,
            battery_v=self._out[_O_BATT_V],
        )

    @property
    def reference(self) -> MotionRef:
        """The shaped reference the SO(3) controller currently tracks (pos, vel, acc, yaw)."""
        s = self._s
        return MotionRef(
            pos_ned_m=s[S_POS : S_POS + 3].copy(),
            vel_ned_mps=s[S_VEL : S_VEL + 3].copy(),
            acc_ned_mps2=s[S_ACC : S_ACC + 3].copy(),
            yaw_rad=float(s[S_YAW]),
        )

    def set_armed(self, armed: bool) -> None:
        """Arm (controller active, rotors at least at idle) or disarm (rotor commands 0)."""
        if armed and not self._armed:
            x = self._x
            shaper_reset(self._s, x[X_POS : X_POS + 3], yaw_from_quat(x[6], x[7], x[8], x[9]), True)
        self._armed = bool(armed)

    def command(self, ref: MotionRef) -> None:
        """Set the motion target (NED; None = not given). The shaped reference stays continuous.

        Position: approach along the braking profile and hold. Velocity: fly it (limits applied); with a
        position too, the position target moves at that velocity. Acceleration: integrated into the
        velocity target (feed-forward). No yaw and no yaw rate: hold the current reference heading. An
        empty reference brakes to a stop and holds.
        """
        pos = _vec3(ref, "pos_ned_m")
        vel = _vec3(ref, "vel_ned_mps")
        acc = _vec3(ref, "acc_ned_mps2")
        s = self._s
        s[F_POS] = 0.0 if pos is None else 1.0
        s[F_VEL] = 0.0 if vel is None else 1.0
        s[F_ACC] = 0.0 if acc is None else 1.0
        if pos is not None:
            s[T_POS : T_POS + 3] = pos
            s[T_POS + 2] = min(s[T_POS + 2], 0.0)
        if vel is not None:
            s[T_VEL : T_VEL + 3] = vel
        elif acc is not None and pos is None:
            s[T_VEL : T_VEL + 3] = s[S_VEL : S_VEL + 3]  # acceleration only: integrate from here
        else:
            s[T_VEL : T_VEL + 3] = 0.0
        s[T_ACC : T_ACC + 3] = 0.0 if acc is None else acc
        if pos is None and vel is None and acc is None:
            s[F_VEL] = 1.0  # brake to a stop, then hold the reference position
        for name, val in (("yaw_rad", ref.yaw_rad), ("yaw_rate_radps", ref.yaw_rate_radps)):
            if val is not None and not math.isfinite(val):
                raise ValueError(f"command: MotionRef.{name} = {val!r} is not finite (use None)")
        if ref.yaw_rad is None and ref.yaw_rate_radps is None:
            s[F_YAW] = 1.0
            s[T_YAW] = s[S_YAW]
        else:
            s[F_YAW] = 0.0 if ref.yaw_rad is None else 1.0
            if ref.yaw_rad is not None:
                s[T_YAW] = float(ref.yaw_rad)
        s[F_YAW_RATE] = 0.0 if ref.yaw_rate_radps is None else 1.0
        s[T_YAW_RATE] = 0.0 if ref.yaw_rate_radps is None else float(ref.yaw_rate_radps)

    def step(self, dt_s: float) -> None:
        """Advance physics and controllers by ``dt_s`` (s), a whole number of physics steps, in one call."""
        n = _steps_for(dt_s, self.physics_dt_s)
        if n == 0:
            return
        quad_run(
            n,
            self.physics_dt_s,
            self.ctrl_every,
            self._counter,
            self._x,
            self._p,
            self._g,
            self._lim,
            self._s,
            self._w_cmd,
            self._fm,
            self._armed,
            self._work,
            self._out,
        )

    def set_param(self, name: str, value: float) -> None:
        """Set a named limit (units in the name); unknown names raise KeyError naming the accepted ones."""
        if name not in _QUAD_LIMIT_INDEX:
            raise KeyError(f"unknown quad parameter {name!r}; accepted: {list(QUAD_PARAMS)}")
        self._lim[_QUAD_LIMIT_INDEX[name]] = _check_limit(name, value)

    def get_params(self) -> dict[str, float]:
        """The settable limits with their current values (units in the names)."""
        return {name: float(self._lim[i]) for name, i in _QUAD_LIMIT_INDEX.items()}


class RoverModel:
    """A planar unicycle ground vehicle with its guidance (implements ``VehicleModel``)."""

    kind = "rover"

    def __init__(self, airframe: RoverAirframe, physics_hz: float = 1000.0, seed: int | None = None) -> None:
        """Build a rover from a validated airframe; ``physics_hz`` in [10, 100000] (Hz)."""
        if not (math.isfinite(physics_hz) and 10.0 <= physics_hz <= 100000.0):
            raise ValueError(f"physics_hz = {physics_hz!r}: accepted range [10, 100000] Hz for the rover")
        self.airframe = airframe
        self.seed = seed
        self.physics_dt_s = 1.0 / physics_hz
        self.ctrl_every = max(1, round(physics_hz / airframe.control_hz))
        rp = np.zeros(N_RP)
        rp[RP_TAU_YAW] = airframe.yaw_rate_time_constant_s
        rp[RP_VMAX] = airframe.max_speed_mps
        rp[RP_AMAX] = airframe.max_accel_mps2
        rp[RP_RMAX] = airframe.max_yaw_rate_radps
        rp[RP_K_HEADING] = airframe.heading_gain_per_s
        rp[RP_K_POS] = airframe.pos_gain_per_s
        rp[RP_ARRIVE] = airframe.arrive_radius_m
        self._rp = rp
        self._counter = np.zeros(1, dtype=np.int64)
        self._tgt = np.zeros(N_RT)
        self._cmd = np.zeros(2)
        self._armed = False
        self._x = np.zeros(7)
        self.reset(np.zeros(3), 0.0)

    def reset(self, pos_ned_m: np.ndarray, yaw_rad: float = 0.0) -> None:
        """Place the rover at rest at ``pos_ned_m`` (m, NED; z is ignored: it lives on z = 0)."""
        pos = np.asarray(pos_ned_m, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(pos)):
            raise ValueError(f"reset(pos_ned_m={pos!r}): accepted: finite")
        self._x = rover_initial_state(float(pos[0]), float(pos[1]), float(yaw_rad))
        self._tgt[:] = 0.0
        self._cmd[:] = 0.0

    @property
    def t_s(self) -> float:
        """Sim time (s)."""
        return int(self._counter[0]) * self.physics_dt_s

    @property
    def state(self) -> VehicleState:
        """Ground-truth state at the current sim time (z = 0, level, on the ground)."""
        x = self._x
        yaw = float(x[R_YAW])
        v = float(x[R_V])
        return VehicleState(
            t_s=self.t_s,
            pos_ned_m=np.array([x[R_N], x[R_E], 0.0]),
            vel_ned_mps=np.array([v * math.cos(yaw), v * math.sin(yaw), 0.0]),
            acc_ned_mps2=np.array([x[R_ACC_N], x[R_ACC_E], 0.0]),
            quat_wxyz=quat_wxyz_from_yaw(yaw),
            omega_frd_radps=np.array([0.0, 0.0, x[R_R]]),
            on_ground=True,
            armed=self._armed,
            extra={
                "speed_mps": v,
                "speed_cmd_mps": float(self._cmd[0]),
                "yaw_rate_cmd_radps": float(self._cmd[1]),
            },
        )

    def set_armed(self, armed: bool) -> None:
        """Arm (guidance active) or disarm (speed and turn-rate commands 0; it brakes at max_accel)."""
        self._armed = bool(armed)

    def command(self, ref: MotionRef) -> None:
        """Set the target (NED; z and vertical components ignored; None = not given).

        Position: drive there and stop. Velocity: follow it (with a position, the goal moves at it).
        Yaw / yaw rate: turn in place once there (or when nothing else is given). Acceleration is ignored.
        """
        pos = _vec3(ref, "pos_ned_m")
        vel = _vec3(ref, "vel_ned_mps")
        t = self._tgt
        t[RF_POS] = 0.0 if pos is None else 1.0
        t[RF_VEL] = 0.0 if vel is None else 1.0
        if pos is not None:
            t[RT_POS : RT_POS + 2] = pos[0:2]
        t[RT_VEL : RT_VEL + 2] = 0.0 if vel is None else vel[0:2]
        t[RF_YAW] = 0.0 if ref.yaw_rad is None else 1.0
        t[RT_YAW] = 0.0 if ref.yaw_rad is None else float(ref.yaw_rad)
        t[RF_YAW_RATE] = 0.0 if ref.yaw_rate_radps is None else 1.0
        t[RT_YAW_RATE] = 0.0 if ref.yaw_rate_radps is None else float(ref.yaw_rate_radps)

    def step(self, dt_s: float) -> None:
        """Advance the rover by ``dt_s`` (s), a whole number of physics steps, in one call."""
        n = _steps_for(dt_s, self.physics_dt_s)
        if n == 0:
            return
        rover_run(
            n,
            self.physics_dt_s,
            self.ctrl_every,
            self._counter,
            self._x,
            self._rp,
            self._tgt,
            self._cmd,
            self._armed,
        )

    def set_param(self, name: str, value: float) -> None:
        """Set a named limit (units in the name); unknown names raise KeyError naming the accepted ones."""
        if name not in _ROVER_LIMIT_INDEX:
            raise KeyError(f"unknown rover parameter {name!r}; accepted: {list(ROVER_PARAMS)}")
        self._rp[_ROVER_LIMIT_INDEX[name]] = _check_limit(name, value)

    def get_params(self) -> dict[str, float]:
        """The settable limits with their current values (units in the names)."""
        return {name: float(self._rp[i]) for name, i in _ROVER_LIMIT_INDEX.items()}


def make_vehicle(
    kind: str,
    *,
    airframe: str | None = None,
    physics_hz: float = 1000.0,
    params: dict[str, float] | None = None,
    seed: int | None = None,
    fdm: str = "native",
    wind: WindConfig | None = None,
) -> QuadModel | RoverModel | JSBSimQuadModel:
    """Build a simulated vehicle implementing :class:`sim.vehicle.VehicleModel`.

    ``kind``: ``"quad"`` or ``"rover"``. ``airframe``: a stem in ``sim/airframes`` or a ``.toml`` path
    (default ``quad_paper`` / ``rover_default``). ``physics_hz``: physics rate (Hz; >= 500 for the quad).
    ``params``: settable limit names (``max_speed_xy_mps``, ...) and/or airframe keys
    (``drag_xy_ns_per_m``, ``control_hz``, ...) by bare name, units as in the names. ``seed``: reserved
    (the models are deterministic). Raises KeyError for unknown names, AirframeError for bad values.
    ``fdm``: flight-dynamics backend of the quad, ``"native"`` (numba, this module) or ``"jsbsim"``
    (:class:`sim.jsbsim.JSBSimQuadModel`, same controller and interface). ``wind``: a
    :class:`sim.wind.WindConfig` (steady + gust + Dryden turbulence, seeded); the rover ignores wind.
    See docs/jsbsim-and-wind.md.
    """
    if fdm not in ("native", "jsbsim"):
        raise ValueError(f"make_vehicle(fdm={fdm!r}): accepted backends: 'native', 'jsbsim'")
    if fdm == "jsbsim" and kind != "quad":
        raise ValueError(f"make_vehicle(kind={kind!r}, fdm='jsbsim'): the JSBSim backend is quad only")
    params = dict(params or {})
    if kind == "quad":
        limit_names: tuple[str, ...] = QUAD_PARAMS
    elif kind == "rover":
        limit_names = ROVER_PARAMS
    else:
        raise ValueError(f"make_vehicle(kind={kind!r}): accepted kinds: 'quad', 'rover'")
    keys = airframe_keys(kind)
    unknown = [k for k in params if k not in keys]
    if unknown:
        raise KeyError(
            f"unknown {kind} parameter(s) {unknown}; accepted: {sorted(set(keys) | set(limit_names))}"
        )
    if kind == "quad":
        af_q = load_quad_airframe(airframe or "quad_paper", overrides=params)
        if fdm == "jsbsim":
            from sim.jsbsim.backend import JSBSimQuadModel

            return JSBSimQuadModel(af_q, physics_hz=physics_hz, seed=seed, wind=wind)
        if wind is not None:
            from sim.wind import WindQuadModel

            return WindQuadModel(af_q, physics_hz=physics_hz, seed=seed, wind=wind)
        return QuadModel(af_q, physics_hz=physics_hz, seed=seed)
    af_r = load_rover_airframe(airframe or "rover_default", overrides=params)
    return RoverModel(af_r, physics_hz=physics_hz, seed=seed)
