"""The ground vehicle: a planar unicycle (:mod:`sim.dynamics.rover`) under its guidance (:mod:`sim.control.rover`).

:class:`RoverModel` keeps state, parameters and targets in flat float64 arrays and advances them in ONE
numba call per :meth:`~RoverModel.step` (:func:`rover_run`: guidance every ``ctrl_every`` physics
steps), so the Python overhead is paid once per ``step()``.
"""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np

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
from sim.dynamics.airframe import RoverAirframe
from sim.dynamics.jitcache import kernel
from sim.dynamics.rover import (
    N_R,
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
from sim.rotation import quat_wxyz_from_yaw
from sim.vehicle import (
    FloatArray,
    IntArray,
    Kinematics,
    MotionRef,
    VehicleState,
    checked_limit,
    motion_vec3,
    physics_steps,
)

__all__ = ["ROVER_PARAMS", "RoverModel", "rover_run"]

ROVER_PARAMS = ("max_speed_mps", "max_accel_mps2", "max_yaw_rate_radps")
_LIMIT_INDEX = MappingProxyType(
    {"max_speed_mps": RP_VMAX, "max_accel_mps2": RP_AMAX, "max_yaw_rate_radps": RP_RMAX}
)


@kernel
def rover_run(
    n_steps: int,
    dt_s: float,
    ctrl_every: int,
    counter: IntArray,
    x: FloatArray,
    rp: FloatArray,
    tgt: FloatArray,
    cmd: FloatArray,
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


def rover_param_vector(af: RoverAirframe) -> FloatArray:
    rp = np.zeros(N_RP)
    rp[RP_TAU_YAW] = af.yaw_rate_time_constant_s
    rp[RP_VMAX] = af.max_speed_mps
    rp[RP_AMAX] = af.max_accel_mps2
    rp[RP_RMAX] = af.max_yaw_rate_radps
    rp[RP_K_HEADING] = af.heading_gain_per_s
    rp[RP_K_POS] = af.pos_gain_per_s
    rp[RP_ARRIVE] = af.arrive_radius_m
    return rp


class RoverModel:
    """A planar unicycle ground vehicle with its guidance (implements ``ResettableModel``)."""

    kind = "rover"
    #: ``step`` of n ticks is bit for bit n steps of one: the kernel's state is all in its arrays
    composable_steps = True

    def __init__(self, airframe: RoverAirframe, physics_hz: float = 1000.0, seed: int | None = None) -> None:
        """Build a rover from a validated airframe; ``physics_hz`` in [10, 100000] (Hz)."""
        if not (math.isfinite(physics_hz) and 10.0 <= physics_hz <= 100000.0):
            raise ValueError(f"physics_hz = {physics_hz!r}: accepted range [10, 100000] Hz for the rover")
        self.airframe = airframe
        self.seed = seed
        self.physics_dt_s = 1.0 / physics_hz
        self.ctrl_every = max(1, round(physics_hz / airframe.control_hz))
        self._param_vector = rover_param_vector(airframe)
        self._counter: IntArray = np.zeros(1, dtype=np.int64)
        self._tgt = np.zeros(N_RT)
        self._cmd = np.zeros(2)
        self._armed = False
        self._state_vector = np.zeros(N_R)
        self.reset(np.zeros(3), 0.0)

    def reset(self, pos_ned_m: FloatArray, yaw_rad: float = 0.0) -> None:
        """Place the rover at rest at ``pos_ned_m`` (m, NED; z is ignored: it lives on z = 0)."""
        pos = np.asarray(pos_ned_m, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(pos)):
            raise ValueError(f"reset(pos_ned_m={pos!r}): accepted: finite")
        self._state_vector = rover_initial_state(float(pos[0]), float(pos[1]), float(yaw_rad))
        self._tgt[:] = 0.0
        self._cmd[:] = 0.0

    def reset_all(
        self,
        pos_ned_m: FloatArray,
        yaw_rad: float = 0.0,
        *,
        seed: int | None = None,
        wind_seed: int | None = None,
    ) -> None:
        """Back to the start as a newly built rover (time 0, disarmed, limits from the airframe), then placed.

        ``seed``: the model's seed from now on (None: keep it); ``wind_seed`` is accepted and ignored (a
        ground vehicle's drag is not modelled).
        """
        if seed is not None:
            self.seed = seed
        self._counter[0] = 0
        self._param_vector[:] = rover_param_vector(self.airframe)
        self._armed = False
        self.reset(pos_ned_m, yaw_rad)

    @property
    def t_s(self) -> float:
        """Sim time (s)."""
        return int(self._counter[0]) * self.physics_dt_s

    @staticmethod
    def _pos_vel(x: list[float]) -> tuple[FloatArray, FloatArray]:
        v, yaw = x[R_V], x[R_YAW]
        return np.array([x[R_N], x[R_E], 0.0]), np.array([v * math.cos(yaw), v * math.sin(yaw), 0.0])

    def kinematics(self) -> Kinematics:
        """Position, velocity and ground contact now: what ``state`` says of them, without the rest."""
        return Kinematics(*self._pos_vel(self._state_vector.tolist()), True)

    @property
    def state(self) -> VehicleState:
        """Ground-truth state at the current sim time (z = 0, level, on the ground)."""
        x = self._state_vector.tolist()  # one conversion instead of seven scalar reads
        yaw = x[R_YAW]
        v = x[R_V]
        speed_cmd, yaw_rate_cmd = self._cmd.tolist()
        pos, vel = self._pos_vel(x)
        return VehicleState(
            t_s=self.t_s,
            pos_ned_m=pos,
            vel_ned_mps=vel,
            acc_ned_mps2=np.array([x[R_ACC_N], x[R_ACC_E], 0.0]),
            quat_wxyz=quat_wxyz_from_yaw(yaw),
            omega_frd_radps=np.array([0.0, 0.0, x[R_R]]),
            on_ground=True,
            armed=self._armed,
            extra={"speed_mps": v, "speed_cmd_mps": speed_cmd, "yaw_rate_cmd_radps": yaw_rate_cmd},
        )

    def set_armed(self, armed: bool) -> None:
        """Arm (guidance active) or disarm (speed and turn-rate commands 0; it brakes at max_accel)."""
        self._armed = bool(armed)

    def command(self, ref: MotionRef) -> None:
        """Set the target (NED; z and vertical components ignored; None = not given).

        Position: drive there and stop. Velocity: follow it (with a position, the goal moves at it).
        Yaw / yaw rate: turn in place once there (or when nothing else is given). Acceleration is ignored.
        """
        pos = motion_vec3(ref, "pos_ned_m")
        vel = motion_vec3(ref, "vel_ned_mps")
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
        n = physics_steps(dt_s, self.physics_dt_s)
        if n == 0:
            return
        rover_run(
            n,
            self.physics_dt_s,
            self.ctrl_every,
            self._counter,
            self._state_vector,
            self._param_vector,
            self._tgt,
            self._cmd,
            self._armed,
        )

    def set_param(self, name: str, value: float) -> None:
        """Set a named limit (units in the name); unknown names raise KeyError naming the accepted ones."""
        if name not in _LIMIT_INDEX:
            raise KeyError(f"unknown rover parameter {name!r}; accepted: {list(ROVER_PARAMS)}")
        self._param_vector[_LIMIT_INDEX[name]] = checked_limit(name, value)

    def get_params(self) -> dict[str, float]:
        """The settable limits with their current values (units in the names)."""
        return {name: float(self._param_vector[i]) for name, i in _LIMIT_INDEX.items()}
