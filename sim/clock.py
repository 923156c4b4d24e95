"""Sim clocks: realtime (optionally sped up) and lockstep.

The vehicle owns time. Sim time is counted in whole autopilot ticks by the autopilot; a clock only says how
many ticks may run now. :class:`RealtimeClock` follows the wall clock times a speed-up factor;
:class:`LockstepClock` grants ticks only when the client asks (MAV_CMD_USER_1, see docs/sim-mavlink.md).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable


class ClockError(ValueError):
    """An invalid clock configuration (e.g. a non-positive speed-up)."""


class RealtimeClock:
    """Sim time = (wall time since start) * ``speedup``; rebased when the CPU falls behind."""

    lockstep = False

    def __init__(self, speedup: float = 1.0, *, wall_s: Callable[[], float] = time.monotonic):
        if not math.isfinite(speedup) or speedup <= 0:
            raise ClockError(f"speedup must be a positive number, got {speedup!r}")
        self.speedup = float(speedup)
        self._wall_s = wall_s
        self._wall0_s = wall_s()
        self._sim0_s = 0.0
        self.slips = 0

    def target_sim_s(self) -> float:
        """Sim time the vehicle should have reached now."""
        return self._sim0_s + (self._wall_s() - self._wall0_s) * self.speedup

    def wall_delay_s(self, sim_t_s: float) -> float:
        """Wall seconds until sim time ``sim_t_s`` is due (0 if already due)."""
        return max(0.0, (sim_t_s - self.target_sim_s()) / self.speedup)

    def rebase(self, sim_t_s: float) -> None:
        """Declare that sim time ``sim_t_s`` is now (after falling behind); counts a slip."""
        self._wall0_s = self._wall_s()
        self._sim0_s = sim_t_s
        self.slips += 1

    def describe(self) -> str:
        """Short text for the ready line."""
        return f"realtime x{self.speedup:g}"


class LockstepClock:
    """Time advances only when granted; ``grant`` adds ticks, ``take`` consumes them one by one."""

    lockstep = True

    def __init__(self) -> None:
        self.granted_ticks = 0

    def grant(self, ticks: int) -> None:
        """Allow ``ticks`` more autopilot ticks."""
        if ticks < 0:
            raise ClockError(f"cannot advance by a negative number of ticks ({ticks})")
        self.granted_ticks += ticks

    def take(self) -> bool:
        """Consume one granted tick; False when none is left."""
        if self.granted_ticks <= 0:
            return False
        self.granted_ticks -= 1
        return True

    def describe(self) -> str:
        """Short text for the ready line."""
        return "lockstep"
