"""The interface between a vehicle's physics and its autopilot layer.

Everything above this file (``sim/autopilot``, ``sim/mavlink_io``) talks to a vehicle only through
:class:`VehicleModel`; everything below it (``sim/dynamics``, ``sim/control``) implements it. The autopilot
layer never knows which airframe or which flight-dynamics backend runs.

Frames: the vehicle's local frame is NED about its own origin (home), metres; the body frame is FRD.
Attitude quaternions are scalar-first ``[w, x, y, z]`` rotating body FRD vectors into local NED.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class MotionRef:
    """A motion reference in local NED, as decoded from a position-target message.

    ``None`` means "not given" (the corresponding type_mask bits were set to ignore). An autopilot layer
    builds this from SET_POSITION_TARGET_LOCAL_NED / GLOBAL_INT after frame conversion.
    """

    pos_ned_m: FloatArray | None = None  # (3,)
    vel_ned_mps: FloatArray | None = None  # (3,)
    acc_ned_mps2: FloatArray | None = None  # (3,)
    yaw_rad: float | None = None
    yaw_rate_radps: float | None = None


@dataclass(frozen=True, slots=True)
class VehicleState:
    """What the vehicle's sensors would report (ground truth here), stamped with sim time."""

    t_s: float
    pos_ned_m: FloatArray  # (3,)
    vel_ned_mps: FloatArray  # (3,)
    acc_ned_mps2: FloatArray  # (3,) kinematic acceleration
    quat_wxyz: FloatArray  # (4,) body FRD -> local NED
    omega_frd_radps: FloatArray  # (3,) body rates
    on_ground: bool
    armed: bool
    extra: dict[str, float] = field(default_factory=dict)  # e.g. thrust_n, rotor speeds, battery_v


class VehicleModel(Protocol):
    """A simulated vehicle: physics plus its inner (attitude/position) controllers.

    The autopilot layer calls :meth:`command` whenever its reference changes and :meth:`step` at the
    physics rate. ``kind`` is ``"quad"`` or ``"rover"``.
    """

    kind: str
    physics_dt_s: float

    @property
    def state(self) -> VehicleState:
        """Ground-truth state at the current sim time."""
        ...

    def set_armed(self, armed: bool) -> None:
        """Arm (motors spin up, controller active) or disarm (motors stop)."""

    def command(self, ref: MotionRef) -> None:
        """Set the reference the vehicle's position controller tracks (limits applied inside)."""

    def step(self, dt_s: float) -> None:
        """Advance physics and controllers by ``dt_s`` (a whole number of physics steps)."""

    def set_param(self, name: str, value: float) -> None:
        """Set a named limit (e.g. ``max_speed_xy_mps``); unknown names raise KeyError."""

    def get_params(self) -> dict[str, float]:
        """The named, settable limits and gains with their current values."""
