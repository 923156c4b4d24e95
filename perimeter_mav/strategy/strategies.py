"""The players' strategies of the paper, and a registry naming them by string.

- defender ``optimal``: toward the optimal breaching point ``B`` at max speed (with dispersal hysteresis).
- defender ``baseline``: toward ``B'``, the base point at the intruder's azimuth, at max speed
  (the paper's comparative study).
- intruder ``optimal``: toward the optimal breaching point ``B`` at max speed (with dispersal hysteresis).
- defender ``predictive``: the optimal strategy decided for the state predicted over the defender's
  identified closed loop (:mod:`perimeter_mav.strategy.predictive`; ``GameParams.model``).
- intruder ``straight``: straight at the nearest perimeter point (its own azimuth).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from perimeter_mav.game.dispersal import DefenderHedge, SideHysteresis
from perimeter_mav.game.errors import GameInputError
from perimeter_mav.game.frames import relative_config
from perimeter_mav.game.pointgame import OptimalAim
from perimeter_mav.strategy.base import (
    Command,
    FloatArray,
    GameParams,
    Observation,
    Role,
    Strategy,
    defender_command,
    intruder_command,
)
from perimeter_mav.strategy.predictive import DefenderPredictive


def _game_decided(defender_pos_g_m: FloatArray, intruder_pos_g_m: FloatArray) -> bool:
    """Algorithm 3, line 2: nothing to compute once ``phi_D = 0`` and ``psi = 0``."""
    cfg = relative_config(defender_pos_g_m, intruder_pos_g_m)
    return not (cfg.phi_rad > 0.0 or abs(cfg.psi_rad) > 0.0)


@dataclass(slots=True)
class _OptimalAim:
    params: GameParams
    policy: OptimalAim = field(init=False)

    def __post_init__(self) -> None:
        rule: DefenderHedge | SideHysteresis
        if getattr(self, "role", "intruder") == "defender":
            rule = DefenderHedge(self.params.hedge_margin)
        else:
            rule = SideHysteresis(self.params.dispersal_margin_s)
        self.policy = OptimalAim(self.params.R, self.params.nu, rule)

    @property
    def hysteresis(self) -> DefenderHedge | SideHysteresis:
        """The dispersal rule in use (its counters tell how often it acted)."""
        rule = self.policy.rule
        assert isinstance(rule, DefenderHedge | SideHysteresis)
        return rule

    def aim_azimuth(self, defender_pos_g_m: FloatArray, intruder_pos_g_m: FloatArray) -> float | None:
        return self.policy.aim_azimuth(defender_pos_g_m, intruder_pos_g_m)


@dataclass(slots=True)
class DefenderOptimal(_OptimalAim):
    """Defender toward the optimal breaching point ``B``."""

    role: Role = field(default="defender", init=False)
    name: str = field(default="optimal", init=False)

    def decide(self, obs: Observation) -> Command:
        """Segment end toward ``B`` (Algorithm 1)."""
        return defender_command(
            self.params, obs.defender_pos_g_m, self.aim_azimuth(obs.defender_pos_g_m, obs.intruder_pos_g_m)
        )


@dataclass(slots=True)
class IntruderOptimal(_OptimalAim):
    """Intruder toward the optimal breaching point ``B``."""

    role: Role = field(default="intruder", init=False)
    name: str = field(default="optimal", init=False)

    def decide(self, obs: Observation) -> Command:
        """Segment end toward ``B`` (Algorithm 2)."""
        return intruder_command(
            self.params, obs.intruder_pos_g_m, self.aim_azimuth(obs.defender_pos_g_m, obs.intruder_pos_g_m)
        )


@dataclass(slots=True)
class DefenderBaseline:
    """Defender toward ``B'``: the base point at the intruder's azimuth (paper, section IV-B)."""

    params: GameParams
    role: Role = field(default="defender", init=False)
    name: str = field(default="baseline", init=False)

    def aim_azimuth(self, defender_pos_g_m: FloatArray, intruder_pos_g_m: FloatArray) -> float | None:
        """Azimuth of the intruder, or None once the game is decided."""
        if _game_decided(defender_pos_g_m, intruder_pos_g_m):
            return None
        return math.atan2(float(intruder_pos_g_m[1]), float(intruder_pos_g_m[0]))

    def decide(self, obs: Observation) -> Command:
        """Segment end toward ``B'``."""
        return defender_command(
            self.params, obs.defender_pos_g_m, self.aim_azimuth(obs.defender_pos_g_m, obs.intruder_pos_g_m)
        )


@dataclass(slots=True)
class IntruderStraight:
    """Intruder straight at the nearest perimeter point (radially inward)."""

    params: GameParams
    role: Role = field(default="intruder", init=False)
    name: str = field(default="straight", init=False)

    def aim_azimuth(self, defender_pos_g_m: FloatArray, intruder_pos_g_m: FloatArray) -> float | None:
        """The intruder's own azimuth."""
        if _game_decided(defender_pos_g_m, intruder_pos_g_m):
            return None
        return math.atan2(float(intruder_pos_g_m[1]), float(intruder_pos_g_m[0]))

    def decide(self, obs: Observation) -> Command:
        """Segment end radially inward."""
        return intruder_command(
            self.params, obs.intruder_pos_g_m, self.aim_azimuth(obs.defender_pos_g_m, obs.intruder_pos_g_m)
        )


REGISTRY: dict[Role, dict[str, Callable[[GameParams], Strategy]]] = {
    "defender": {"optimal": DefenderOptimal, "baseline": DefenderBaseline, "predictive": DefenderPredictive},
    "intruder": {"optimal": IntruderOptimal, "straight": IntruderStraight},
}


def strategy_names(role: Role) -> list[str]:
    """The registered strategy names for a role."""
    return sorted(REGISTRY[role])


def make_strategy(role: str, name: str, params: GameParams) -> Strategy:
    """A fresh strategy by name, e.g. ``make_strategy("defender", "baseline", params)``."""
    if role not in REGISTRY:
        raise GameInputError("role", role, "'defender' or 'intruder'")
    table = REGISTRY[role]
    if name not in table:
        raise GameInputError(f"{role} strategy", name, "one of " + ", ".join(repr(n) for n in sorted(table)))
    return table[name](params)
