"""The Strategy protocol: an observation of both agents (the paper's cross feedback) -> a commanded point.

Everything is in the game frame G (:mod:`perimeter_mav.game.frames`). A strategy also exposes
``aim_azimuth`` so that the first-order game can play it directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.closedloop import POINT_MODEL, ClosedLoopModel
from perimeter_mav.game.errors import GameInputError
from perimeter_mav.game.frames import norm
from perimeter_mav.game.moves import breaching_point, move_defender_arc, move_defender_eq9, move_intruder

FloatArray = NDArray[np.float64]
Role = Literal["defender", "intruder"]


@dataclass(frozen=True, slots=True)
class GameParams:
    """What the strategies need to know about the game. Lengths m, speeds m/s."""

    R: float
    nu: float  # speed ratio the optimal strategies assume (the paper uses 1 even when v_A/v_D = 0.6)
    dl: float  # defender's segment length (carrot distance), Algorithm 1
    dl_prime: float  # intruder's segment length, Algorithm 2
    v_D: float = 1.0  # defender's commanded speed (velocity feed-forward)
    v_A: float = 1.0  # intruder's commanded speed
    defender_step: Literal["eq9", "arc"] = "eq9"
    dispersal_margin_s: float = 0.05  # intruder's side hysteresis
    hedge_margin: float = 0.05  # defender's continuous hedge, in units of R / v_D
    #: the defender's closed loop (commanded velocity -> vehicle velocity) the ``predictive`` strategy plans
    #: on; the point particle (no lag, no delay) by default, and always in the first-order game
    model: ClosedLoopModel = POINT_MODEL

    def __post_init__(self) -> None:
        """Validate, naming the offending field."""
        for name in ("R", "dl", "dl_prime", "v_D", "v_A"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise GameInputError(name, v, "a finite number > 0")
        if not (math.isfinite(self.nu) and 0.0 < self.nu <= 1.0):
            raise GameInputError("nu", self.nu, "in (0, 1]")
        if self.dl > 2.0 * self.R:
            raise GameInputError("dl", self.dl, f"<= 2R = {2 * self.R!r}")
        if self.defender_step not in ("eq9", "arc"):
            raise GameInputError("defender_step", self.defender_step, "'eq9' or 'arc'")
        for name in ("dispersal_margin_s", "hedge_margin"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise GameInputError(name, v, ">= 0 seconds")
        if not isinstance(self.model, ClosedLoopModel):
            raise GameInputError("model", self.model, "a ClosedLoopModel")


@dataclass(frozen=True, slots=True)
class Observation:
    """Both agents' latest states in the game frame (cross feedback).

    The velocities are what the vehicles report (None where unknown, e.g. the first-order game); only the
    ``predictive`` defender uses them.
    """

    t_s: float
    defender_pos_g_m: FloatArray  # (3,)
    intruder_pos_g_m: FloatArray  # (3,)
    defender_vel_g_mps: FloatArray | None = None  # (3,)
    intruder_vel_g_mps: FloatArray | None = None  # (3,)


@dataclass(frozen=True, slots=True)
class Command:
    """A strategy's output for one tick."""

    pos_g_m: FloatArray  # (3,) segment end (D' or A'): the position setpoint
    vel_g_mps: FloatArray  # (3,) velocity feed-forward toward the aim at the commanded speed
    aim_g_m: FloatArray | None  # (3,) the aim point on the base circle (B, or B' for the baseline)
    aim_azimuth_rad: float | None


class Strategy(Protocol):
    """A player's strategy."""

    role: Role
    name: str

    def aim_azimuth(self, defender_pos_g_m: FloatArray, intruder_pos_g_m: FloatArray) -> float | None:
        """Absolute azimuth of the aim point on the base circle, or None to hold."""

    def decide(self, obs: Observation) -> Command:
        """The command for this tick."""


def defender_command(params: GameParams, defender_pos_g_m: FloatArray, aim: float | None) -> Command:
    """Segment end along the defender's great circle toward ``aim`` plus the tangent velocity there."""
    d = np.asarray(defender_pos_g_m, dtype=float)
    if aim is None:
        return Command(d.copy(), np.zeros(3), None, None)
    b = breaching_point(aim, params.R)
    if params.defender_step == "eq9":
        psi_d = math.atan2(d[1], d[0])
        phi_d = math.atan2(max(d[2], 0.0), math.hypot(d[0], d[1]))
        pos = move_defender_eq9(psi_d, phi_d, aim, params.R, params.dl)
    else:
        pos = move_defender_arc(d, b, params.R, params.dl)
    delta = pos - d
    n = norm(delta)
    vel = delta * (params.v_D / n) if n > 0.0 else np.zeros(3)
    return Command(pos, vel, b, aim)


def intruder_command(params: GameParams, intruder_pos_g_m: FloatArray, aim: float | None) -> Command:
    """Segment end on the straight line toward ``aim`` plus the velocity along it."""
    a = np.asarray(intruder_pos_g_m, dtype=float)
    if aim is None:
        return Command(a.copy(), np.zeros(3), None, None)
    pos = move_intruder(a, aim, params.R, params.dl_prime)
    pos[2] = a[2]  # a low-flying intruder keeps its altitude; a ground vehicle has z = 0 anyway
    delta = pos - a
    delta[2] = 0.0
    n = norm(delta)
    vel = delta * (params.v_A / n) if n > 0.0 else np.zeros(3)
    return Command(pos, vel, breaching_point(aim, params.R), aim)
