"""A quadrotor = one controller + one plant (+ a wind the plant samples): :class:`QuadVehicle`.

The three roles, each behind one boundary:

- :class:`sim.control.quad.QuadController`: the flight controller (shaper, SO(3) law, mixer, land latch)
  with its one kernel :func:`~sim.control.quad.controller_tick`; the same on every backend;
- a :class:`QuadPlant`: a flight-dynamics backend, rotor commands in, state out (the native numba rigid
  body :class:`sim.dynamics.native_quad.NativeQuadPlant`, JSBSim's
  :class:`sim.jsbsim.backend.JSBSimQuadPlant`); a third backend is one new file implementing
  :class:`QuadPlant` (and its line in ``sim.models.QUAD_FDMS``);
- a :class:`sim.wind.WindConfig`, whose :class:`~sim.wind.WindField` the plant samples on its grid.

:class:`QuadVehicle` owns sim time (the physics-step counter, which also sets the controller's phase),
implements :class:`sim.vehicle.ResettableModel` and delegates the rest.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Protocol

import numpy as np

from sim.control.quad import C_TOUCHED, QuadController, controller_tick
from sim.dynamics.airframe import QuadAirframe
from sim.vehicle import FloatArray, IntArray, Kinematics, MotionRef, VehicleState, physics_steps
from sim.wind import WindConfig

__all__ = ["QuadPlant", "QuadPlantFactory", "QuadVehicle", "RotorCommandedQuad", "fly_controller_over_rotors"]


class QuadPlant(Protocol):
    """A quadrotor flight-dynamics backend: rotor commands in, rigid-body state out, and nothing else.

    The seam is :meth:`run_rotors`: ``n_steps`` physics steps under four commanded rotor speeds (rad/s,
    PX4 numbering: 0 front-right CCW, 1 back-left CCW, 2 front-left CW, 3 back-right CW), held over the
    steps, each rotor following its command with the motor lag; commands are clamped to
    ``[0, rotor_speed_max_radps]``. Whoever computes them -- the project's controller
    (:func:`fly_controller_over_rotors`), someone else's firmware (:class:`RotorCommandedQuad`) -- the
    plant is the same. ``state_vector`` is the state in the shared layout
    (``sim.dynamics.quadrotor.X_*``: home-NED position and velocity, quaternion body FRD -> NED, body rates,
    rotor speeds, charge drawn), current after every run. A plant may also offer
    ``run_with_controller(n_steps, counter, ctl)``: the same as :func:`fly_controller_over_rotors`, bit for
    bit, faster (the native plant's one compiled call per ``step``, docs/sim-physics.md).
    """

    fdm_name: str
    physics_dt_s: float
    state_vector: FloatArray

    @property
    def on_ground(self) -> bool:
        """Ground contact in the last physics step (or since placed)."""
        ...

    def reset_all(self, wind: WindConfig | None) -> None:
        """As built with ``wind``: no charge drawn, the wind's random stream from its seed."""

    def place(self, pos_ned_m: FloatArray, yaw_rad: float, rotor_radps: float) -> None:
        """At rest at ``pos_ned_m`` (m, NED) facing ``yaw_rad`` (rad), rotors at ``rotor_radps``; charge kept."""

    def run_rotors(self, n_steps: int, counter: IntArray, rotor_cmd_radps: FloatArray) -> bool:
        """``n_steps`` physics steps (counted in ``counter[0]``) under these held rotor speed commands (rad/s).

        Returns whether any of the steps touched the ground.
        """
        ...

    def vehicle_state(self, t_s: float, armed: bool) -> VehicleState:
        """The ground truth at ``t_s`` (s) (arrays are copies)."""
        ...

    def wind_ned_mps(self) -> FloatArray:
        """The wind (m/s, NED) acting now."""
        ...


ControllerLoop = Callable[[int, IntArray, QuadController], None]


def fly_controller_over_rotors(
    plant: QuadPlant, n_steps: int, counter: IntArray, ctl: QuadController
) -> None:
    """The project's controller as one client of the rotor seam: ``n_steps`` physics steps of ``plant``.

    At every controller tick (``counter[0] % ctl.ctrl_every == 0``, before the step) the controller's
    kernel runs on the plant's state with its ground contact (the last step's, and any since the last
    tick, kept in ``ctl.block[C_TOUCHED]`` between calls); its rotor commands are then held through
    :meth:`QuadPlant.run_rotors` until the next tick.
    """
    block = ctl.block
    every = ctl.ctrl_every
    left = n_steps
    while left > 0:
        phase = int(counter[0]) % every
        if phase == 0:
            touched = bool(block[C_TOUCHED] > 0.5)
            controller_tick(plant.state_vector, block, ctl.armed, plant.on_ground, touched, ctl.ctrl_dt_s)
            block[C_TOUCHED] = 0.0
        m = min(left, every - phase)
        if plant.run_rotors(m, counter, ctl.rotor_cmd_radps):
            block[C_TOUCHED] = 1.0
        left -= m


class QuadPlantFactory(Protocol):
    """A plant class: ``factory(airframe, physics_hz, wind)`` builds a :class:`QuadPlant`."""

    def __call__(self, airframe: QuadAirframe, physics_hz: float, wind: WindConfig | None) -> QuadPlant:
        """Build the plant (loads whatever the backend needs)."""
        ...


class _QuadBody:
    """A plant with its physics-step counter (sim time) and wind: what both kinds of quadrotor are made of."""

    kind = "quad"

    def __init__(
        self, airframe: QuadAirframe, plant: QuadPlantFactory, physics_hz: float, wind: WindConfig | None
    ) -> None:
        if not (math.isfinite(physics_hz) and 500.0 <= physics_hz <= 100000.0):
            raise ValueError(f"physics_hz = {physics_hz!r}: accepted range [500, 100000] Hz for the quad")
        self.airframe = airframe
        self.wind = wind
        self.physics_dt_s = 1.0 / physics_hz
        self._plant = plant(airframe, physics_hz, wind)
        self.fdm_name = self._plant.fdm_name
        self._counter: IntArray = np.zeros(1, dtype=np.int64)

    @property
    def plant(self) -> QuadPlant:
        """The flight-dynamics backend."""
        return self._plant

    @property
    def t_s(self) -> float:
        """Sim time (s): physics steps taken times the physics step."""
        return int(self._counter[0]) * self.physics_dt_s

    @staticmethod
    def _position(pos_ned_m: FloatArray) -> FloatArray:
        """``pos_ned_m`` as a (3,) float array where a vehicle may be placed (finite, on or above ground)."""
        pos = np.asarray(pos_ned_m, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(pos)) or pos[2] > 0.0:
            raise ValueError(f"reset(pos_ned_m={pos!r}): accepted: finite, z_ned <= 0 (ground at 0)")
        return pos

    def _state(self, armed: bool) -> VehicleState:
        """The plant's ground truth now (arrays are copies); with wind, ``extra`` has it."""
        st = self._plant.vehicle_state(self.t_s, armed)
        if self.wind is not None:
            w = self._plant.wind_ned_mps()
            st.extra["wind_north_mps"] = float(w[0])
            st.extra["wind_east_mps"] = float(w[1])
            st.extra["wind_down_mps"] = float(w[2])
        return st


class QuadVehicle(_QuadBody):
    """A quadrotor: :class:`QuadController` over a :class:`QuadPlant` (implements ``ResettableModel``).

    ``plant``: the backend's plant class (``NativeQuadPlant``, ``JSBSimQuadPlant``, ...); ``physics_hz``
    in [500, 100000] Hz; ``seed``: kept for the model's random elements (none yet besides the wind,
    which has its own seed); ``wind``: ``None`` (calm) or a :class:`~sim.wind.WindConfig`.
    """

    def __init__(
        self,
        airframe: QuadAirframe,
        plant: QuadPlantFactory,
        *,
        physics_hz: float = 1000.0,
        seed: int | None = None,
        wind: WindConfig | None = None,
    ) -> None:
        """Build controller and plant; the vehicle starts disarmed at rest at the origin, t = 0."""
        super().__init__(airframe, plant, physics_hz, wind)
        self.seed = seed
        self._ctl = QuadController(airframe, physics_hz)
        self.ctrl_every = self._ctl.ctrl_every
        fused: ControllerLoop | None = getattr(self._plant, "run_with_controller", None)
        self._fly: ControllerLoop = fused or functools.partial(fly_controller_over_rotors, self._plant)
        self.reset(np.zeros(3), 0.0)

    @property
    def controller(self) -> QuadController:
        """The flight controller (shaper, SO(3) law, mixer, land latch)."""
        return self._ctl

    def reset(self, pos_ned_m: FloatArray, yaw_rad: float = 0.0) -> None:
        """Place the vehicle at rest at ``pos_ned_m`` (m, NED; z <= 0) facing ``yaw_rad`` (rad).

        The reference and target become "hold here"; sim time keeps running. If armed and placed in the
        air, rotors start at hover speed; otherwise they start stopped. The battery is not recharged.
        """
        pos = self._position(pos_ned_m)
        airborne = pos[2] < 0.0
        rotor = self.airframe.hover_rotor_speed_radps if self._ctl.armed and airborne else 0.0
        self._plant.place(pos, float(yaw_rad), rotor)
        self._ctl.hold(self._plant.state_vector, float(yaw_rad), self._plant.on_ground)

    def reset_all(
        self,
        pos_ned_m: FloatArray,
        yaw_rad: float = 0.0,
        *,
        seed: int | None = None,
        wind_seed: int | None = None,
    ) -> None:
        """Back to the start, bit for bit as a newly built vehicle, then placed as :meth:`reset` does.

        Time counter to 0, disarmed, limits back to the airframe's values, battery full, the plant as
        built and the wind's random stream restarted from its seed. ``seed``: the model's seed from now on
        (None: keep it); ``wind_seed``: the turbulence seed from now on (None: keep the wind's own).
        """
        if seed is not None:
            self.seed = seed
        if wind_seed is not None and self.wind is not None:
            self.wind = dataclasses.replace(self.wind, seed=wind_seed)
        self._counter[0] = 0
        self._ctl.reset_all()
        self._plant.reset_all(self.wind)
        self.reset(np.zeros(3), 0.0)  # as the constructor does, so both paths take the same steps
        self.reset(pos_ned_m, yaw_rad)

    @property
    def state(self) -> VehicleState:
        """Ground-truth state at the current sim time (arrays are copies); with wind, ``extra`` has it."""
        return self._state(self._ctl.armed)

    @property
    def composable_steps(self) -> bool:
        """Whether one ``step`` of n ticks is bit for bit n steps of one (the plant says; lockstep folding)."""
        return bool(getattr(self._plant, "composable_steps", False))

    def kinematics(self) -> Kinematics:
        """Position, velocity and ground contact now: what ``state`` says of them, without the rest."""
        c = self._plant.state_vector[0:6].copy()
        return Kinematics(c[0:3], c[3:6], bool(self._plant.on_ground))

    @property
    def reference(self) -> MotionRef:
        """The shaped reference the SO(3) controller currently tracks (pos, vel, acc, yaw)."""
        return self._ctl.reference

    def set_armed(self, armed: bool) -> None:
        """Arm (controller active, rotors at least at idle) or disarm (rotor commands 0)."""
        self._ctl.set_armed(self._plant.state_vector, armed)

    def command(self, ref: MotionRef) -> None:
        """Set the motion target (NED; None = not given): :meth:`QuadController.command`."""
        self._ctl.command(ref)

    def step(self, dt_s: float) -> None:
        """Advance physics and controller by ``dt_s`` (s), a whole number of physics steps."""
        n = physics_steps(dt_s, self.physics_dt_s)
        if n:
            self._fly(n, self._counter, self._ctl)

    def set_param(self, name: str, value: float) -> None:
        """Set a named limit (units in the name); unknown names raise KeyError naming the accepted ones."""
        self._ctl.set_param(name, value)

    def get_params(self) -> dict[str, float]:
        """The settable limits with their current values (units in the names)."""
        return self._ctl.get_params()


class RotorCommandedQuad(_QuadBody):
    """A quadrotor flown by someone else's motor outputs: rotor speed commands in, state out.

    The plant of any backend (``plant``: its class, as for :class:`QuadVehicle`) without the project's
    controller. :meth:`step` holds four commanded rotor speeds (rad/s, PX4 numbering: 0 front-right CCW,
    1 back-left CCW, 2 front-left CW, 3 back-right CW; clamped to ``[0, rotor_speed_max_radps]``) for
    ``dt_s``, each rotor following its command with the motor lag; :attr:`state` is the ground truth after
    it. A firmware bridge sits on top (its motor outputs -> rotor speeds, its sensors <- ``state``): the
    mapping from PWM or normalised throttle to rotor speed is the bridge's, as ArduPilot's SIM_JSON sends
    PWM and RotorPy's ``Multirotor`` takes ``cmd_motor_speeds`` in rad/s, this seam's unit.
    ``state.armed`` says whether any rotor is commanded to turn.
    """

    def __init__(
        self,
        airframe: QuadAirframe,
        plant: QuadPlantFactory,
        *,
        physics_hz: float = 1000.0,
        wind: WindConfig | None = None,
    ) -> None:
        """Build the plant; at rest at the origin, rotors stopped, t = 0."""
        super().__init__(airframe, plant, physics_hz, wind)
        self._rotor_cmd: FloatArray = np.zeros(4)
        self.touched_ground = True  # ground contact in any physics step of the last step()
        self.reset(np.zeros(3), 0.0)

    @property
    def rotor_cmd_radps(self) -> FloatArray:
        """The rotor speed commands held now (rad/s; a copy)."""
        return self._rotor_cmd.copy()

    def reset(self, pos_ned_m: FloatArray, yaw_rad: float = 0.0, rotor_radps: float = 0.0) -> None:
        """At rest at ``pos_ned_m`` (m, NED; z <= 0) facing ``yaw_rad``, rotors turning at ``rotor_radps``.

        The rotors are commanded at that speed too, until the next :meth:`step`; sim time keeps running.
        """
        pos = self._position(pos_ned_m)
        if not (math.isfinite(rotor_radps) and 0.0 <= rotor_radps <= self.airframe.rotor_speed_max_radps):
            raise ValueError(
                f"reset(rotor_radps={rotor_radps!r}): accepted [0, {self.airframe.rotor_speed_max_radps:g}] rad/s"
            )
        self._plant.place(pos, float(yaw_rad), float(rotor_radps))
        self._rotor_cmd[:] = rotor_radps
        self.touched_ground = self._plant.on_ground

    def reset_all(self, pos_ned_m: FloatArray, yaw_rad: float = 0.0, rotor_radps: float = 0.0) -> None:
        """Back to the start (time 0, battery full, the plant as built), then placed as :meth:`reset` does."""
        self._counter[0] = 0
        self._plant.reset_all(self.wind)
        self.reset(pos_ned_m, yaw_rad, rotor_radps)

    def step(self, dt_s: float, rotor_cmd_radps: FloatArray) -> None:
        """Advance ``dt_s`` (s, whole physics steps) with these four rotor speed commands (rad/s) held."""
        cmd = np.asarray(rotor_cmd_radps, dtype=np.float64).reshape(4)
        if not all(map(math.isfinite, cmd.tolist())):
            raise ValueError(f"step(rotor_cmd_radps={cmd!r}): accepted: four finite rotor speeds, rad/s")
        n = physics_steps(dt_s, self.physics_dt_s)
        self._rotor_cmd[:] = cmd
        self.touched_ground = self._plant.run_rotors(n, self._counter, cmd) if n else False

    def run(self, n_steps: int, rotor_cmd_radps: FloatArray) -> None:
        """:meth:`step` of ``n_steps`` physics steps without its checks: a firmware bridge's hot path.

        ``rotor_cmd_radps``: a float64 array of shape (4,) with finite values (the bridge's ESC map makes
        them); the plant clamps them as always.
        """
        self._rotor_cmd[:] = rotor_cmd_radps
        self.touched_ground = self._plant.run_rotors(n_steps, self._counter, rotor_cmd_radps)

    @property
    def state(self) -> VehicleState:
        """Ground-truth state at the current sim time (arrays are copies); with wind, ``extra`` has it."""
        return self._state(bool(np.any(self._rotor_cmd > 0.0)))
