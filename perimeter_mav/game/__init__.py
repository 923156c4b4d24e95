"""The hemisphere perimeter-defense game as pure math (no I/O, no clock, no globals).

See :mod:`perimeter_mav.game.frames` for the game frame and sign conventions.
"""

from perimeter_mav.game.breaching import (
    BreachingArrays,
    BreachingSolution,
    optimal_breaching,
    payoff,
    solve,
    solve_many,
    target_times,
)
from perimeter_mav.game.errors import GameInputError
from perimeter_mav.game.moves import (
    breaching_point,
    move_defender_arc,
    move_defender_eq9,
    move_intruder,
    strategy_step,
)
from perimeter_mav.game.pointgame import PointGameConfig, PointGameResult, play_point_game

__all__ = [
    "BreachingArrays",
    "BreachingSolution",
    "GameInputError",
    "PointGameConfig",
    "PointGameResult",
    "breaching_point",
    "move_defender_arc",
    "move_defender_eq9",
    "move_intruder",
    "optimal_breaching",
    "payoff",
    "play_point_game",
    "solve",
    "solve_many",
    "strategy_step",
    "target_times",
]
