"""The plants a firmware drives: the quadrotor at the rotor seam, the rover by speed and turn rate.

Both hold the last command between the firmware's frames (a zero-order hold, as the ESCs do) and advance
in whole physics steps; :attr:`FirmwarePlant.state` is the ground truth the sensors are made from.

- :class:`QuadFirmwarePlant`: a :class:`~sim.quad_vehicle.RotorCommandedQuad` (the native plant or JSBSim,
  with wind) under four rotor speed commands (rad/s);
- :class:`RoverFirmwarePlant`: the rover's unicycle (:func:`sim.dynamics.rover.rover_step`: speed and
  turn-rate limits, acceleration limit, turn-rate lag) under a speed (m/s) and turn-rate (rad/s) command,
  without the project's guidance.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from sim.dynamics.airframe import RoverAirframe, load_rover_airframe
from sim.dynamics.rover import R_ACC_E, R_ACC_N, R_E, R_N, R_R, R_V, R_YAW, rover_initial_state, rover_step
from sim.models import make_rotor_quad
from sim.quad_vehicle import RotorCommandedQuad
from sim.rotation import quat_wxyz_from_yaw
from sim.rover_vehicle import rover_param_vector
from sim.vehicle import FloatArray, VehicleState, physics_steps
from sim.wind import WindConfig

__all__ = ["KINEMATICS", "FirmwarePlant", "QuadFirmwarePlant", "RoverFirmwarePlant", "make_firmware_plant"]

#: the layout of :meth:`FirmwarePlant.kinematics`: position (m, NED), velocity (m/s, NED), attitude
#: quaternion (w, x, y, z; body FRD -> NED), body rates (rad/s, FRD), kinematic acceleration (m/s^2, NED;
#: the quadrotor's is the velocity change over the last advance, what an accelerometer integrates over it)
KINEMATICS = (
    ("pos_ned_m", 3),
    ("vel_ned_mps", 3),
    ("quat_wxyz", 4),
    ("omega_frd_radps", 3),
    ("acc_ned_mps2", 3),
)


class FirmwarePlant(Protocol):
    """A plant under a firmware's held command (see the module docstring)."""

    kind: str
    physics_dt_s: float

    @property
    def t_s(self) -> float:
        """Sim time (s): physics steps taken times the physics step."""
        ...

    @property
    def state(self) -> VehicleState:
        """The ground truth now (arrays are copies)."""
        ...

    def kinematics(self) -> list[float]:
        """The ground truth's kinematics now, 16 numbers (the firmware's hot path): :data:`KINEMATICS`."""
        ...

    def advance(self, dt_s: float) -> None:
        """``dt_s`` (s, whole physics steps) under the held command."""

    def reset(self) -> None:
        """Back to the start as built: time 0, at rest at the origin facing the initial yaw, command 0."""


class QuadFirmwarePlant:
    """A quadrotor plant under four held rotor speed commands (rad/s, the seam's numbering)."""

    kind = "quad"

    def __init__(self, quad: RotorCommandedQuad, yaw_rad: float = 0.0) -> None:
        """At rest at the origin facing ``yaw_rad``, rotors stopped."""
        self.quad = quad
        self.physics_dt_s = quad.physics_dt_s
        self.yaw0_rad = yaw_rad
        self.airframe = quad.airframe
        self._cmd: FloatArray = np.zeros(4)
        self._x = (
            quad.plant.state_vector
        )  # the plant's state (layout sim.dynamics.quadrotor.X_*), kept current
        self._acc = [0.0, 0.0, 0.0]
        self._steps_of: dict[float, int] = {}  # physics steps of an advance's dt (the same few, every frame)
        self.reset()

    @property
    def t_s(self) -> float:
        """Sim time (s)."""
        return self.quad.t_s

    def hold(self, rotor_cmd_radps: list[float]) -> None:
        """Command these rotor speeds (rad/s) until the next command."""
        cmd = self._cmd
        cmd[0], cmd[1], cmd[2], cmd[3] = rotor_cmd_radps

    def advance(self, dt_s: float) -> None:
        """``dt_s`` (s, whole physics steps) under the held rotor commands."""
        n = self._steps_of.get(dt_s)
        if n is None:
            n = self._steps_of[dt_s] = physics_steps(dt_s, self.physics_dt_s)
        if n == 0:
            return
        x = self._x
        v0 = x[3:6].tolist()
        self.quad.run(n, self._cmd)
        v1 = x[3:6].tolist()
        dt = n * self.physics_dt_s
        self._acc = [(v1[0] - v0[0]) / dt, (v1[1] - v0[1]) / dt, (v1[2] - v0[2]) / dt]

    def kinematics(self) -> list[float]:
        """Position, velocity, quaternion, body rates (the plant's state) and the acceleration of the last advance."""
        out: list[float] = self._x[0:13].tolist()
        out.extend(self._acc)
        return out

    @property
    def state(self) -> VehicleState:
        """The ground truth now; ``armed`` is whether any rotor is commanded to turn."""
        return self.quad.state

    def reset(self) -> None:
        """Time 0, battery full, at rest at the origin facing the initial yaw, rotors stopped."""
        self._cmd[:] = 0.0
        self._acc = [0.0, 0.0, 0.0]
        self.quad.reset_all(np.zeros(3), self.yaw0_rad)


class RoverFirmwarePlant:
    """The rover's unicycle under a held speed (m/s) and turn-rate (rad/s, positive clockwise) command."""

    kind = "rover"

    def __init__(self, airframe: RoverAirframe, physics_hz: float, yaw_rad: float = 0.0) -> None:
        """At rest at the origin facing ``yaw_rad``; ``physics_hz`` in [10, 100000] Hz."""
        if not (math.isfinite(physics_hz) and 10.0 <= physics_hz <= 100000.0):
            raise ValueError(f"physics_hz = {physics_hz!r}: accepted range [10, 100000] Hz for the rover")
        self.airframe = airframe
        self.physics_dt_s = 1.0 / physics_hz
        self.yaw0_rad = yaw_rad
        self._params = rover_param_vector(airframe)
        self._x: FloatArray = rover_initial_state(0.0, 0.0, yaw_rad)
        self._steps = 0
        self._v_cmd = 0.0
        self._r_cmd = 0.0

    @property
    def t_s(self) -> float:
        """Sim time (s)."""
        return self._steps * self.physics_dt_s

    def hold(self, speed_mps: float, yaw_rate_radps: float) -> None:
        """Command this forward speed (m/s) and turn rate (rad/s) until the next command."""
        self._v_cmd = float(speed_mps)
        self._r_cmd = float(yaw_rate_radps)

    def advance(self, dt_s: float) -> None:
        """``dt_s`` (s) under the held command (the unicycle's limits and lag apply)."""
        x, rp, dt, v, r = self._x, self._params, self.physics_dt_s, self._v_cmd, self._r_cmd
        for _ in range(physics_steps(dt_s, dt)):
            rover_step(x, v, r, rp, dt)
            self._steps += 1

    def kinematics(self) -> list[float]:
        """Position, velocity, quaternion, body rates and acceleration now (on the ground plane, level)."""
        x = self._x.tolist()
        yaw, v = x[R_YAW], x[R_V]
        c, s = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
        vn, ve = v * math.cos(yaw), v * math.sin(yaw)
        return [
            x[R_N],
            x[R_E],
            0.0,
            vn,
            ve,
            0.0,
            c,
            0.0,
            0.0,
            s,
            0.0,
            0.0,
            x[R_R],
            x[R_ACC_N],
            x[R_ACC_E],
            0.0,
        ]

    @property
    def state(self) -> VehicleState:
        """The ground truth now (on the ground plane, level)."""
        x = self._x.tolist()
        yaw, v = x[R_YAW], x[R_V]
        return VehicleState(
            t_s=self.t_s,
            pos_ned_m=np.array([x[R_N], x[R_E], 0.0]),
            vel_ned_mps=np.array([v * math.cos(yaw), v * math.sin(yaw), 0.0]),
            acc_ned_mps2=np.array([x[R_ACC_N], x[R_ACC_E], 0.0]),
            quat_wxyz=quat_wxyz_from_yaw(yaw),
            omega_frd_radps=np.array([0.0, 0.0, x[R_R]]),
            on_ground=True,
            armed=self._v_cmd != 0.0 or self._r_cmd != 0.0,
            extra={"speed_mps": v, "speed_cmd_mps": self._v_cmd, "yaw_rate_cmd_radps": self._r_cmd},
        )

    def reset(self) -> None:
        """Time 0, at rest at the origin facing the initial yaw, command 0."""
        self._x = rover_initial_state(0.0, 0.0, self.yaw0_rad)
        self._steps = 0
        self._v_cmd = self._r_cmd = 0.0


def make_firmware_plant(
    kind: str,
    *,
    airframe: str | None,
    physics_hz: float,
    fdm: str = "native",
    wind: WindConfig | None = None,
    yaw_rad: float = 0.0,
    params: dict[str, float] | None = None,
) -> QuadFirmwarePlant | RoverFirmwarePlant:
    """The plant a firmware drives: ``kind`` "quad" (``fdm`` native | jsbsim, ``wind``) or "rover".

    ``params``: quadrotor airframe keys by bare name (``make_rotor_quad``); the rover takes none.
    """
    if kind == "quad":
        quad = make_rotor_quad(airframe=airframe, physics_hz=physics_hz, params=params, fdm=fdm, wind=wind)
        return QuadFirmwarePlant(quad, yaw_rad)
    if kind == "rover":
        if fdm != "native":
            raise ValueError(f"fdm = {fdm!r}: the rover has one model only (native)")
        return RoverFirmwarePlant(load_rover_airframe(airframe or "rover_default"), physics_hz, yaw_rad)
    raise ValueError(f"kind = {kind!r}: accepted 'quad', 'rover'")
