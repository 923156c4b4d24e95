"""The interface between a vehicle's physics and its autopilot layer.

Everything above this file (``sim/autopilot``, ``sim/mavlink_io``) talks to a vehicle only through
:class:`VehicleModel`; everything below it (``sim/dynamics``, ``sim/control``) implements it. The autopilot
layer never knows which airframe or which flight-dynamics backend runs.

Frames: the vehicle's local frame is NED about its own origin (home), metres; the body frame is FRD.
Attitude quaternions are scalar-first ``[w, x, y, z]`` rotating body FRD vectors into local NED.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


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


class Kinematics(NamedTuple):
    """The part of :class:`VehicleState` the autopilot's own tick reads (its checks), cheap to take.

    The same values as the model's ``state`` at that instant (copies). A model may offer
    ``kinematics()``; the autopilot then builds the whole state only when something needs it (telemetry).
    """

    pos_ned_m: FloatArray  # (3,)
    vel_ned_mps: FloatArray  # (3,)
    on_ground: bool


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


class ResettableModel(VehicleModel, Protocol):
    """A :class:`VehicleModel` that can be placed, and brought back to its start for reuse between runs.

    ``reset`` places the vehicle at rest (sim time, limits, arming and battery charge carry on);
    ``reset_all`` is a fresh start: the model then behaves bit for bit like a newly built one.
    """

    @property
    def t_s(self) -> float:
        """Sim time (s): physics steps taken since creation (or the last ``reset_all``) times the step."""
        ...

    def reset(self, pos_ned_m: FloatArray, yaw_rad: float = 0.0) -> None:
        """Place the vehicle at rest at ``pos_ned_m`` (m, NED) facing ``yaw_rad`` (rad); target: hold here."""

    def reset_all(
        self,
        pos_ned_m: FloatArray,
        yaw_rad: float = 0.0,
        *,
        seed: int | None = None,
        wind_seed: int | None = None,
    ) -> None:
        """Back to the start, as a new model: time 0, disarmed, limits from the airframe, fresh random streams.

        Then placed at ``pos_ned_m`` facing ``yaw_rad`` as :meth:`reset` does. ``seed``: the model's seed
        from now on (None: keep it). ``wind_seed``: the turbulence seed from now on (None: the wind's own).
        """


@functools.lru_cache(maxsize=16)  # asked every autopilot tick, almost always with the same two values
def physics_steps(dt_s: float, physics_dt_s: float) -> int:
    """``dt_s`` (s) as a whole number of physics steps of ``physics_dt_s`` (s); ValueError if it is not one."""
    n = round(dt_s / physics_dt_s)
    if n < 0 or abs(n * physics_dt_s - dt_s) > 1e-9 * max(1.0, abs(dt_s)):
        raise ValueError(f"step(dt_s={dt_s!r}): not a whole number of physics steps of {physics_dt_s!r} s")
    return int(n)


def motion_vec3(ref: MotionRef, name: str) -> FloatArray | None:
    """The field ``name`` of ``ref`` as a finite float64 ``(3,)`` array, or None when not given."""
    v = getattr(ref, name)
    if v is None:
        return None
    a: FloatArray = np.asarray(v, dtype=np.float64).reshape(3)
    if not all(map(math.isfinite, a.tolist())):
        raise ValueError(f"command: MotionRef.{name} = {a!r} is not finite (use None for 'not given')")
    return a


def checked_limit(name: str, value: float) -> float:
    """A settable limit's new value as a float: finite and > 0, else ValueError naming the parameter."""
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"set_param({name!r}, {value!r}): accepted values are finite and > 0")
    return v
