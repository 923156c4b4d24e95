"""The anti-chattering rule near the dispersal surface ``psi = 0``.

On the dispersal surface the payoff has two symmetric maxima ``+-theta``; just off it, the global maximum is
on the side of ``sign(psi)`` and a second, slightly worse local maximum persists on the other side. A
strategy that always takes the global maximum flips its breaching point from one side to the other every
time ``psi`` changes sign, which in closed loop happens every tick (the players chatter about ``psi = 0``).

Two rules, one per player, both with a payoff margin ``margin_s`` (seconds):

*Intruder: side hysteresis.* The intruder commits to a side ``sigma in {-1, +1}`` of the
defender's azimuth. Each tick it keeps aiming at the local maximum on side ``sigma`` as long as that maximum
exists and its payoff is within ``margin_s`` seconds of the global maximum; otherwise it switches to the
global maximum's side. The first decision (and a decision on the surface itself) takes the global maximum,
with the tie on the surface broken toward ``+theta``. The price is bounded: the chosen point's payoff is never
more than ``margin_s`` from optimal.

*Defender: continuous hedge.* While both local maxima exist, the defender cannot know which one the intruder
will take, and committing to one hands the intruder the other. It aims at a blend of the two breaching
angles, ``theta = w theta_best + (1 - w) theta_other`` with ``w = min(1, 1/2 + gap / (2 margin))`` and
``gap = p(theta_best) - p(theta_other) >= 0``: midway between them on the dispersal surface (straight down
its own meridian, toward the intruder's azimuth), sliding continuously to the global maximum as one side
becomes better for the intruder by ``margin * R / v_D`` or more (the margin is relative, so the rule, like
the game, is scale invariant). A continuous feedback law cannot chatter, even
when the vehicle lags its commands (a bang-bang choice between the sides does, with a period set by the
vehicle's response); it keeps ``psi`` near 0 while the defender descends at full speed -- the full-speed
version of the sliding motion that tick-to-tick chattering approximates at reduced speed. The defender's
default margin (``DEFAULT_HEDGE_MARGIN`` = 0.05 R / v_D) is wider than the intruder's: a real vehicle
overshoots the intruder's azimuth by a few hundredths of a radian, which already opens a payoff gap of tenths
of a second at R = 10 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from perimeter_mav.game import _kernels
from perimeter_mav.game.breaching import validate_config

DEFAULT_MARGIN_S = 0.05
DEFAULT_HEDGE_MARGIN = 0.05  # the defender's margin, in units of R / v_D (0.5 s at R = 10 m, v_D = 1 m/s)
# The far-side maximum is only looked for within this band of the dispersal surface. Off the surface the
# payoff gap between the two maxima grows like |psi| (times R / v); for any R above ~0.2 m a 0.05 s margin is
# exceeded well inside 0.25 rad, so the search (~10 us) is skipped where it cannot change the answer.
TIE_BAND_RAD = 0.25


@dataclass(slots=True)
class SideHysteresis:
    """Stateful chooser of the breaching angle with side hysteresis (see the module docstring)."""

    margin_s: float = DEFAULT_MARGIN_S
    side: int = 0  # 0 = not committed yet
    switches: int = 0

    def choose(self, psi: float, phi: float, r: float, R: float, nu: float, v_D: float = 1.0) -> float:
        """The breaching angle (relative to the defender's azimuth) to aim at this tick."""
        psi, phi, r, R, nu = validate_config(psi, phi, r, R, nu)
        theta, _, _ = _kernels.solve_one(psi, phi, r, R, nu)
        side = 1 if theta > 0.0 else (-1 if theta < 0.0 else 0)
        if side == 0 or self.side == 0 or side == self.side:
            if side != 0 and side != self.side:
                self.switches += self.side != 0
                self.side = side
            return float(theta)
        other, found = _kernels.solve_far_side(psi, phi, r, R, nu)
        if found and math.copysign(1.0, other) == self.side:
            p_best = _payoff(theta, psi, phi, r, R, nu, v_D)
            p_kept = _payoff(other, psi, phi, r, R, nu, v_D)
            if p_best - p_kept <= self.margin_s:
                return float(other)
        self.side = side
        self.switches += 1
        return float(theta)


def _payoff(theta: float, psi: float, phi: float, r: float, R: float, nu: float, v_D: float) -> float:
    tau_d, tau_a = _kernels.target_times(theta, phi, psi, r, R, v_D, nu * v_D)
    return float(tau_d - tau_a)


@dataclass(slots=True)
class DefenderHedge:
    """The defender's tie rule near the dispersal surface (see the module docstring)."""

    margin: float = DEFAULT_HEDGE_MARGIN  # fraction of R / v_D
    hedged_ticks: int = 0

    def choose(self, psi: float, phi: float, r: float, R: float, nu: float, v_D: float = 1.0) -> float:
        """The breaching angle (relative to the defender's azimuth) to aim at this tick."""
        psi, phi, r, R, nu = validate_config(psi, phi, r, R, nu)
        theta, _, flag = _kernels.solve_one(psi, phi, r, R, nu)
        if flag == _kernels.FLAG_DISPERSAL:
            self.hedged_ticks += 1
            return 0.0
        if flag == _kernels.FLAG_STRAIGHT_IN or abs(psi) > TIE_BAND_RAD:
            return float(theta)
        other, found = _kernels.solve_far_side(psi, phi, r, R, nu)
        if found:
            gap = _payoff(theta, psi, phi, r, R, nu, v_D) - _payoff(other, psi, phi, r, R, nu, v_D)
            margin_s = self.margin * R / v_D
            w = 1.0 if margin_s <= 0.0 else min(1.0, 0.5 + max(gap, 0.0) / (2.0 * margin_s))
            if w < 1.0:
                self.hedged_ticks += 1
                return w * float(theta) + (1.0 - w) * float(other)
        return float(theta)
