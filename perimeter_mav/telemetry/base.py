"""The Recorder protocol the runner calls; a null recorder for tests and for runs without recording."""

from __future__ import annotations

from typing import Any, Protocol


class Recorder(Protocol):
    """Receives the game as it is played (see the runner for the exact calls)."""

    def scene(self, *, R_m: float, fence_radius_m: float, fence_altitude_m: float) -> None:
        """Static scene, logged once."""

    def tick(self, t_s: float, tick: int, data: dict[str, Any]) -> None:
        """One cross-feedback tick: states, setpoints, breaching point, payoff, latency."""

    def event(self, t_s: float, text: str) -> None:
        """A discrete event (start, terminal event, failsafe, link loss)."""

    def close(self) -> None:
        """Flush and close."""


class NullRecorder:
    """Records nothing."""

    def scene(self, *, R_m: float, fence_radius_m: float, fence_altitude_m: float) -> None:
        """Nothing."""

    def tick(self, t_s: float, tick: int, data: dict[str, Any]) -> None:
        """Nothing."""

    def event(self, t_s: float, text: str) -> None:
        """Nothing."""

    def close(self) -> None:
        """Nothing."""
