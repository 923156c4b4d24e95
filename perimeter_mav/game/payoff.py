"""The pairwise payoff of a team game: every defender's one-vs-one game against every intruder, N x M at once.

The local game of a defender ``i`` and an intruder ``k`` is the paper's one-vs-one game: its value is the
payoff ``p_ik = tau_D - tau_A`` (eq. 3) at the intruder's optimal breaching point against that defender,
with the players' own speeds. ``p_ik < 0``: the defender gets there first, it *wins* the pair -- playing the
one-vs-one optimal strategy against ``k`` it captures ``k`` whatever ``k`` does (the value is a saddle
point). The decomposition of Shishika & Kumar (docs/teams.md) builds the team's defense from these pairs.

The speed ratio of a pair is the scenario's ``nu`` when it sets one, else ``v_A / v_D`` of the pair. A pair
whose ratio is above 1 (the intruder faster) is outside the solver's domain and outside the game the
defender can win: the payoff is computed with ``nu = 1`` (the domain's edge: its strategies play that) and
the pair is never *winning* (:attr:`PairPayoff.in_domain`).

:func:`most_threatening` is the intruders' rule: each plays the one-vs-one optimal strategy against the
defender that threatens it most, the one of the lowest payoff against it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from perimeter_mav.game import _team_kernels
from perimeter_mav.game.errors import GameInputError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: an intruder keeps the defender it plays against until another one's payoff against it is lower by this
#: much, in units of R / v_A (0.625 s at R = 10 m, v_A = 0.8 m/s): relative, so the rule is scale invariant
#: like the game (the defender's dispersal hedge, DEFAULT_HEDGE_MARGIN, is the same fraction of R / v_D)
THREAT_MARGIN = 0.05


@dataclass(frozen=True, slots=True)
class PairPayoff:
    """The local games of every pair at one instant; (N, M) arrays, defender ``i`` by intruder ``k``.

    Built by :func:`pair_payoffs` (one compiled call computes the payoffs and every mask a policy reads).
    """

    payoff_s: FloatArray  # tau_D - tau_A at the optimal breaching point (> 0: the intruder first); +inf: out
    breaching_azimuth_rad: FloatArray  # absolute azimuth of that breaching point (NaN: pair out of the game)
    tau_defender_s: FloatArray  # the defender's great-circle time to it
    tau_intruder_s: FloatArray  # the intruder's straight-line time to it
    nu: FloatArray  # the pair's speed ratio (the scenario's, or v_A / v_D)
    delay_s: FloatArray  # how much later than straight in the intruder breaches against this defender
    straight_s: FloatArray  # (M,) each intruder's time to the perimeter straight in, (r - R) / v_A
    theta_rad: FloatArray  # the breaching angle from the defender's azimuth (the solver's theta*)
    solver_flag: NDArray[np.int8]  # the solver's outcome flag (_kernels.FLAG_*; -1: pair out of the game)
    margin_s: FloatArray  # (M,) THREAT_MARGIN R / v_A: the intruders' hysteresis of most_threatening
    active: BoolArray  # pairs whose two players are both in the game
    in_domain: BoolArray  # ... and whose intruder is no faster than its defender (nu <= 1)
    winning: BoolArray  # ... and which the defender wins (p < 0)
    defender_active: BoolArray  # (N,) defenders with an intruder in the game
    intruder_active: BoolArray  # (M,) intruders in the game

    @property
    def shape(self) -> tuple[int, int]:
        """``(N, M)``."""
        n, m = self.payoff_s.shape
        return n, m


def _positions(name: str, value: ArrayLike) -> FloatArray:
    a = np.array(value, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 1:
        raise GameInputError(name, a.shape, "an (n, 3) array of game-frame positions, n >= 1")
    if not np.isfinite(a).all():
        raise GameInputError(name, a.tolist(), "finite positions (m)")
    return a


def _speeds(name: str, value: ArrayLike, n: int) -> FloatArray:
    v = np.array(np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)))  # a writable copy: numba
    # compiles a kernel again for read-only arrays
    if not (np.isfinite(v).all() and (v > 0.0).all()):
        raise GameInputError(name, v.tolist(), "finite speeds > 0 (m/s)")
    return v


def _mask(name: str, value: ArrayLike | None, n: int) -> BoolArray:
    if value is None:
        return np.ones(n, np.bool_)
    m = np.array(value, dtype=np.bool_)
    if m.shape != (n,):
        raise GameInputError(name, m.shape, f"a boolean array of shape ({n},)")
    return m


def pair_payoffs(
    defender_pos_g_m: ArrayLike,
    intruder_pos_g_m: ArrayLike,
    defender_speed_mps: ArrayLike,
    intruder_speed_mps: ArrayLike,
    R: float,
    *,
    nu: float | None = None,
    defender_active: ArrayLike | None = None,
    intruder_active: ArrayLike | None = None,
) -> PairPayoff:
    """The payoff of every (defender, intruder) pair, in one compiled call over the N x M pairs.

    Positions in the game frame, (N, 3) and (M, 3) (an intruder's height is ignored: it is on the ground);
    speeds (N,) and (M,) (or one number each). ``nu``: the speed ratio every pair assumes (None: each
    pair's own ``v_A / v_D``). A player inactive in a mask (captured, breached) gives its pairs
    ``payoff = +inf``. Each entry is what :func:`perimeter_mav.game.breaching.solve` and
    :func:`~perimeter_mav.game.breaching.target_times` give for the pair's relative coordinates
    (:func:`~perimeter_mav.game.frames.relative_config`), to rounding: the kernel computes the coordinates
    itself (tests/unit/game/test_payoff.py).
    """
    if not (isinstance(R, (int, float)) and math.isfinite(R) and R > 0.0):
        raise GameInputError("R", R, "a finite number > 0 (metres)")
    if nu is not None and not (isinstance(nu, (int, float)) and math.isfinite(nu) and 0.0 < nu <= 1.0):
        raise GameInputError("nu", nu, "in (0, 1], or None for each pair's v_A / v_D")
    D = _positions("defender_pos_g_m", defender_pos_g_m)
    A = _positions("intruder_pos_g_m", intruder_pos_g_m)
    n, m = D.shape[0], A.shape[0]
    vD = _speeds("defender_speed_mps", defender_speed_mps, n)
    vA = _speeds("intruder_speed_mps", intruder_speed_mps, m)
    d_on = _mask("defender_active", defender_active, n)
    a_on = _mask("intruder_active", intruder_active, m)
    return pair_payoffs_checked(D, A, vD, vA, float(R), nu, d_on, a_on)


def pair_payoffs_checked(
    D: FloatArray,
    A: FloatArray,
    vD: FloatArray,
    vA: FloatArray,
    R: float,
    nu: float | None,
    d_on: BoolArray,
    a_on: BoolArray,
    out: PairPayoff | None = None,
) -> PairPayoff:
    """:func:`pair_payoffs` on arguments already checked (the team game's every tick).

    ``out``: a payoff of the same shape whose arrays are overwritten and returned in a new record (a game
    loop's buffers, its previous tick's payoff: that one must not be read any more).
    """
    n, m = D.shape[0], A.shape[0]
    if out is not None and out.shape == (n, m):
        p, th, td, ta, nu_, dl = (
            out.payoff_s,
            out.breaching_azimuth_rad,
            out.tau_defender_s,
            out.tau_intruder_s,
            out.nu,
            out.delay_s,
        )
        straight, theta, flag = out.straight_s, out.theta_rad, out.solver_flag
        act, dom, win, d_act, a_act = (
            out.active,
            out.in_domain,
            out.winning,
            out.defender_active,
            out.intruder_active,
        )
    else:
        p, th, td, ta, nu_, dl, theta = (np.empty((n, m)) for _ in range(7))
        act, dom, win = (np.empty((n, m), np.bool_) for _ in range(3))
        straight, d_act, a_act = np.empty(m), np.empty(n, np.bool_), np.empty(m, np.bool_)
        flag = np.empty((n, m), np.int8)
    nu_fixed = -1.0 if nu is None else float(nu)
    _team_kernels.pair_payoffs(
        D, A, vD, vA, R, nu_fixed, d_on, a_on, p, th, td, ta, nu_, dl, straight, theta, flag, act, dom, win,
        d_act, a_act,
    )  # fmt: skip
    margin = THREAT_MARGIN * R / vA if out is None else out.margin_s
    return PairPayoff(p, th, td, ta, nu_, dl, straight, theta, flag, margin, act, dom, win, d_act, a_act)


def most_threatening(
    payoff: PairPayoff,
    *,
    current: Sequence[int | None] | None = None,
    margin: float = THREAT_MARGIN,
) -> tuple[int | None, ...]:
    """Each intruder's opponent: the defender with the lowest payoff against it (None: it is out).

    Defenders in the solver's domain first (a slower defender is no threat while a faster one is in the
    game); ties to the lower index. ``current``: the opponents of the previous tick; an intruder keeps its
    opponent while that one's payoff is within ``margin R / v_A`` of the lowest (so it does not switch back
    and forth between two nearly equal threats, e.g. two defenders closing in on it).
    """
    cur = np.full(payoff.shape[1], -1, np.int64)
    if current is not None:
        cur[:] = [-1 if c is None else c for c in current]
    return tuple(None if j < 0 else j for j in threats_array(payoff, cur, margin).tolist())


def threats_array(
    payoff: PairPayoff, current: NDArray[np.int64], margin: float = THREAT_MARGIN
) -> NDArray[np.int64]:
    """:func:`most_threatening` on index arrays (-1: none), for a game loop's every tick."""
    out = np.empty(payoff.shape[1], np.int64)
    margins = payoff.margin_s if margin == THREAT_MARGIN else payoff.margin_s * (margin / THREAT_MARGIN)
    _team_kernels.threats(payoff.payoff_s, payoff.in_domain, current, margins, out)
    return out
