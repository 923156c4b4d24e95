"""Defender and intruder strategies (Algorithms 1-3) behind one protocol, named by string."""

from perimeter_mav.strategy.base import Command, GameParams, Observation, Strategy
from perimeter_mav.strategy.strategies import REGISTRY, make_strategy, strategy_names

__all__ = ["REGISTRY", "Command", "GameParams", "Observation", "Strategy", "make_strategy", "strategy_names"]
