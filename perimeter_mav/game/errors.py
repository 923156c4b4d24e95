"""Typed errors of the game core."""

from __future__ import annotations


class GameInputError(ValueError):
    """An argument of a game function is outside the range the game is defined on.

    Carries the argument's name, the value given and a human-readable accepted range, so that a CLI can
    print one clear line.
    """

    def __init__(self, name: str, value: object, accepted: str) -> None:
        self.name = name
        self.value = value
        self.accepted = accepted
        super().__init__(f"{name}={value!r} is not accepted: {name} must be {accepted}")
