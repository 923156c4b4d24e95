"""How each intruder's game ends on vehicles: breach, capture, the defender reaching the base, timeout.

One copy of the rules for every game the runner and the replay judge, one defender against one intruder
included (:class:`~perimeter_mav.runner.outcome.TerminalDetector` is this judge with one of each). Fed the
players' game-frame positions tick by tick, :meth:`TeamJudge.check` says which intruders left the game in
the tick and which defenders first reached the base:

- ``breach``: the intruder within R of the centre (on the ground), it scores and leaves;
- ``capture``: a defender below ``base_tolerance_m`` within ``capture_radius_m`` (arc along the base) of the
  intruder's azimuth, the intruder outside R: it leaves, the defender plays on. The intruder's opponent is
  tried first, then the others in their order; a pair whose intruder is faster than its defender is out of
  the one-vs-one game's domain and cannot capture (as in the first-order team game);
- ``defender_base``: a defender's first time below the base tolerance, recorded; terminal only in a
  one-vs-one game read that way (``[game] terminal = "defender_base"``);
- ``timeout``: ``max_game_time_s`` of game time: every intruder still in the game leaves with it.

The instant and both positions of a breach and of a defender's reaching the base are interpolated linearly
inside the last tick, between the pair's positions of the tick before and of this one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.game.frames import relative_config
from perimeter_mav.records import TerminalRecord
from perimeter_mav.scenario import Scenario

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class IntruderOut:
    """An intruder that left the game: its event (with both positions at its instant) and the defender."""

    intruder: int
    record: TerminalRecord  # the event, its instant, the defender's and the intruder's positions
    defender: int | None  # capture: the capturer; breach: the intruder's opponent; timeout: its opponent


@dataclass(frozen=True, slots=True)
class TeamVerdict:
    """What one tick's positions say."""

    out: tuple[IntruderOut, ...]  # intruders that left the game in this tick
    based: tuple[tuple[int, TerminalRecord], ...]  # defenders that first reached the base in this tick
    over: bool  # every intruder is out (or the one-vs-one game ended at the base)


#: the verdict of almost every tick: nothing happened, the game goes on
QUIET = TeamVerdict((), (), False)


class TeamJudge:
    """The end of each intruder's game (see the module docstring)."""

    def __init__(self, s: Scenario, n_defenders: int, n_intruders: int) -> None:
        """``s``: the shared parameters (R, tolerances, time limit, the one-vs-one terminal reading)."""
        self.s = s
        self.n_defenders = n_defenders
        self.n_intruders = n_intruders
        self.intruder_in = [True] * n_intruders
        self.base_records: list[TerminalRecord | None] = [None] * n_defenders
        # the last tick that played on: its time and everyone's positions (the interpolation's start)
        self._prev: tuple[float, Sequence[FloatArray], Sequence[FloatArray]] | None = None

    def check(
        self,
        t: float,
        defender_pos_g_m: Sequence[FloatArray],
        intruder_ground_g_m: Sequence[FloatArray],
        *,
        opponent: Sequence[int | None],
        target: Sequence[int | None],
        defender_in: Sequence[bool] | None = None,
        can_capture: NDArray[np.bool_] | None = None,
    ) -> TeamVerdict:
        """The verdict on one tick at game time ``t`` (module docstring).

        ``opponent[k]``: the defender intruder ``k`` plays; ``target[i]``: the intruder defender ``i`` plays
        (the base record's intruder); ``defender_in``: defenders still in the game (all by default);
        ``can_capture[i, k]``: the pair is in the one-vs-one game's domain (all by default).
        """
        s = self.s
        pd, pa = defender_pos_g_m, intruder_ground_g_m
        if t < s.max_game_time_s and self._quiet(pd, pa, defender_in):
            self._prev = (t, pd, pa)
            return QUIET
        outs: list[IntruderOut] = []
        for k in range(self.n_intruders):
            if not self.intruder_in[k]:
                continue
            hit = self._hit(k, pd, pa, opponent[k], defender_in, can_capture)
            if hit is not None:
                event, i = hit
                outs.append(IntruderOut(k, self._record(t, pd, pa, i, k, event), i))
        based = []
        for i in range(self.n_defenders):
            playing = defender_in is None or defender_in[i]
            if self.base_records[i] is None and playing and float(pd[i][2]) <= s.base_tolerance_m:
                rec = self._record(t, pd, pa, i, target[i], "defender_base")
                self.base_records[i] = rec
                based.append((i, rec))
        if (
            s.terminal == "defender_base"
            and not outs
            and based
            and self.n_intruders == 1
            and self.intruder_in[0]
        ):
            outs.append(IntruderOut(0, based[0][1], based[0][0]))  # the one-vs-one comparative study's end
        out_now = {o.intruder for o in outs}
        if t >= s.max_game_time_s:
            for k in range(self.n_intruders):
                if self.intruder_in[k] and k not in out_now:
                    outs.append(
                        IntruderOut(k, self._record(t, pd, pa, opponent[k], k, "timeout"), opponent[k])
                    )
        for o in outs:
            self.intruder_in[o.intruder] = False
        over = not any(self.intruder_in)
        if not over:
            self._prev = (t, pd, pa)
        return TeamVerdict(tuple(outs), tuple(based), over)

    def _quiet(
        self, pd: Sequence[FloatArray], pa: Sequence[FloatArray], defender_in: Sequence[bool] | None
    ) -> bool:
        """Nothing can happen this tick (the loop's common case, judged cheaply).

        An intruder still plays, every one that does is outside R, every defender that plays is above the
        base tolerance (so none can capture or reach the base); the caller checks the time limit.
        """
        R = self.s.R_m
        playing = False
        for k, inside in enumerate(self.intruder_in):
            if inside:
                if math.hypot(float(pa[k][0]), float(pa[k][1])) <= R:
                    return False
                playing = True
        if not playing:
            return False
        tol = self.s.base_tolerance_m
        for i in range(self.n_defenders):
            if (defender_in is None or defender_in[i]) and float(pd[i][2]) <= tol:
                return False
        return True

    def _hit(
        self,
        k: int,
        pd: Sequence[FloatArray],
        pa: Sequence[FloatArray],
        opponent: int | None,
        defender_in: Sequence[bool] | None,
        can_capture: NDArray[np.bool_] | None,
    ) -> tuple[str, int | None] | None:
        """Intruder ``k``'s event this tick and the defender it concerns, or None."""
        s = self.s
        R = s.R_m
        if opponent is not None and defender_in is not None and not defender_in[opponent]:
            opponent = None
        if math.hypot(float(pa[k][0]), float(pa[k][1])) <= R:
            return "breach", opponent
        order = [] if opponent is None else [opponent]
        order += [i for i in range(self.n_defenders) if i != opponent]
        for i in order:
            if defender_in is not None and not defender_in[i]:
                continue
            if can_capture is not None and not can_capture[i, k]:
                continue
            if float(pd[i][2]) <= s.base_tolerance_m:
                psi = relative_config(pd[i], pa[k]).psi_rad
                if R * abs(psi) <= s.capture_radius_m:
                    return "capture", i
        return None

    def _record(
        self,
        t: float,
        pd: Sequence[FloatArray],
        pa: Sequence[FloatArray],
        i: int | None,
        k: int | None,
        event: str,
    ) -> TerminalRecord:
        """Both positions at the event, linearly interpolated to the crossing inside the last tick."""
        d = pd[i] if i is not None else np.full(3, math.nan)
        a = pa[k] if k is not None else np.full(3, math.nan)
        prev = self._prev
        if prev is not None and event in ("breach", "defender_base") and i is not None and k is not None:
            tp, pd_prev, pa_prev = prev
            pdp, pap = pd_prev[i], pa_prev[k]
            if event == "breach":
                before, after = math.hypot(*pap[:2]) - self.s.R_m, math.hypot(*a[:2]) - self.s.R_m
            else:
                before, after = pdp[2] - self.s.base_tolerance_m, d[2] - self.s.base_tolerance_m
            frac = 1.0
            if before > 0 >= after and before != after:
                frac = before / (before - after)
            d = pdp + frac * (d - pdp)
            a = pap + frac * (a - pap)
            t = tp + frac * (t - tp)
        return TerminalRecord(event, t, d, a)
