"""The assignment of a team game on vehicles as the game loop keeps it, tick by tick, for whoever needs it.

The steps of :meth:`perimeter_mav.runner.team_loop.TeamGameLoop._assign` over the players' game-frame
positions (the replay of a team .tlog runs them on the logged positions; a lockstep log holds the very
positions the runner decided on, so the same steps give the same assignment, switch for switch):

- the first tick: the matching over the defender-winning pairs, the captures it guarantees;
- every tick of a team game (not one defender against one intruder: nothing to assign there): the pairs'
  payoffs over the players still in the game, the scenario's policy (each defender's intruder, every switch
  with its reason), each intruder's opponent (the defender threatening it most), the opponents each intruder
  played in order, and each defender's breaching point (its pair's optimal one).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.game.assignment import Assignment, make_policy, max_winning_matching
from perimeter_mav.game.payoff import PairPayoff, most_threatening, pair_payoffs, pair_payoffs_checked
from perimeter_mav.records import SwitchRecord
from perimeter_mav.team_scenario import TeamScenario

FloatArray = NDArray[np.float64]


class AssignmentView:
    """Each defender's intruder and each intruder's opponent over a team game (see the module docstring)."""

    def __init__(self, ts: TeamScenario) -> None:
        """Nothing assigned yet: ``target`` / ``opponent`` as the game loop starts them."""
        self.ts = ts
        n, m = len(ts.defenders), len(ts.intruders)
        self.duel = n == 1 and m == 1
        self.defenders = [p.name for p in ts.defenders]
        self.intruders = [p.name for p in ts.intruders]
        self.v_defender = np.array([p.speed_mps for p in ts.defenders], dtype=float)
        self.v_intruder = np.array([p.speed_mps for p in ts.intruders], dtype=float)
        ratio = self.v_intruder[None, :] / self.v_defender[:, None]
        #: pairs in the one-vs-one game's domain (a faster intruder cannot be captured by the azimuth rule)
        self.can_capture = np.ones((n, m), np.bool_) if ts.nu is not None else ratio <= 1.0
        self.policy = make_policy(ts.policy)
        self.target: tuple[int | None, ...] = (0,) if self.duel else (None,) * n
        self.opponent: tuple[int | None, ...] = (0,) if self.duel else (None,) * m
        self.opponents: list[list[str]] = [[] for _ in range(m)]  # per intruder: the defenders it played
        self.switches: list[SwitchRecord] = []
        self.guaranteed_pairs: dict[int, int] | None = None  # the matching at the first tick
        self.breaching_rad = np.full(n, math.nan)  # each defender's pair's optimal breaching azimuth
        self._changed: str | None = None  # a defender left: the next assignment is made afresh (why)
        self._before_change: list[str | None] = []  # each defender's intruder before that

    def defender_left(self, name: str) -> None:
        """A defender left the game: the team changed.

        The assignment is made afresh among the others (as at the start), its switches said as
        ``team_changed``.
        """
        self._before_change = [None if k is None else self.intruders[k] for k in self.target]
        self.policy.reset()
        self._changed = f"{name} left the game"

    def update(
        self,
        t: float,
        pd: Sequence[FloatArray],
        pa_ground: Sequence[FloatArray],
        defender_in: Sequence[bool],
        intruder_in: Sequence[bool],
    ) -> list[SwitchRecord]:
        """One tick at game time ``t`` (after the judge): the assignment and opponents; the tick's switches."""
        if self.duel:
            if self.guaranteed_pairs is None:
                self._guarantee(pd, pa_ground)
            return []
        d_in, a_in = np.array(defender_in, dtype=np.bool_), np.array(intruder_in, dtype=np.bool_)
        D, A = np.array(pd, dtype=np.float64), np.array(pa_ground, dtype=np.float64)
        if np.isfinite(D).all() and np.isfinite(A).all():  # the rest was checked with the scenario
            pay = pair_payoffs_checked(
                D, A, self.v_defender, self.v_intruder, self.ts.R_m, self.ts.nu, d_in, a_in
            )
        else:  # says which positions are wrong
            pay = pair_payoffs(
                D, A, self.v_defender, self.v_intruder, self.ts.R_m, nu=self.ts.nu,
                defender_active=d_in, intruder_active=a_in,
            )  # fmt: skip
        if self.guaranteed_pairs is None:
            self._guarantee(pd, pa_ground, pay)
        asg: Assignment = self.policy.assign(
            D, A, R=self.ts.R_m, defender_speed_mps=self.v_defender, intruder_speed_mps=self.v_intruder,
            defender_active=d_in, intruder_active=a_in, nu=self.ts.nu, payoff=pay,
        )  # fmt: skip
        fresh = self._switches(t, asg, defender_in)
        self.target = asg.target
        opponent = most_threatening(pay, current=self.opponent)
        for k, j in enumerate(opponent):
            if j is not None and j != self.opponent[k]:
                self.opponents[k].append(self.defenders[j])
        self.opponent = opponent
        self._breaching(pay, defender_in, intruder_in)
        return fresh

    def _guarantee(
        self, pd: Sequence[FloatArray], pa_ground: Sequence[FloatArray], pay: PairPayoff | None = None
    ) -> None:
        if pay is None:
            pay = pair_payoffs(
                np.array(pd), np.array(pa_ground), self.v_defender, self.v_intruder, self.ts.R_m,
                nu=self.ts.nu,
            )  # fmt: skip
        self.guaranteed_pairs = max_winning_matching(pay)
        if self.duel:
            self.opponents[0].append(self.defenders[0])

    def _switches(self, t: float, asg: Assignment, defender_in: Sequence[bool]) -> list[SwitchRecord]:
        """The assignment's switches of the tick as records (after a change of team: what changed, and why)."""
        changed, self._changed = self._changed, None
        out = []
        for sw in asg.switches:
            if not defender_in[sw.defender]:
                continue
            frm = None if sw.from_intruder is None else self.intruders[sw.from_intruder]
            to = None if sw.to_intruder is None else self.intruders[sw.to_intruder]
            reason, detail = sw.reason, sw.detail
            if changed is not None:
                frm, reason, detail = self._before_change[sw.defender], "team_changed", changed
                if frm == to:
                    continue  # kept its intruder through the change
            out.append(SwitchRecord(t, self.defenders[sw.defender], frm, to, reason, detail))
        self.switches += out
        return out

    def _breaching(self, pay: PairPayoff, defender_in: Sequence[bool], intruder_in: Sequence[bool]) -> None:
        """Each playing defender's pair's breaching azimuth (NaN: nobody to play), as the loop draws it."""
        for i, k in enumerate(self.target):
            if defender_in[i]:
                on = k is not None and intruder_in[k]
                self.breaching_rad[i] = (
                    math.nan if k is None or not on else float(pay.breaching_azimuth_rad[i, k])
                )


def switch_text(sw: SwitchRecord) -> str:
    """A switch as the game loop's event log says it: ``d2: a1 -> a3 (captures_more: ...)``."""
    detail = f": {sw.detail}" if sw.detail else ""
    return f"{sw.defender}: {sw.from_intruder or 'none'} -> {sw.to_intruder or 'none'} ({sw.reason}{detail})"
