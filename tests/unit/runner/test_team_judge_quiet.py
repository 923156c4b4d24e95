"""The team judge's cheap verdict for a quiet tick is the full rules' verdict, tick by tick.

Random team games (2 v 3) whose players wander across the perimeter, the base tolerance and the time limit,
with defenders leaving the game: the judge with its quiet-tick short cut and one that always applies every
rule must give the same verdicts, the same records and the same interpolation start.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from perimeter_mav.runner.team_judge import QUIET, TeamJudge, TeamVerdict
from perimeter_mav.scenario import from_mapping

S = from_mapping({"game": {"R_m": 10.0, "max_game_time_s": 3.0}})
N, M = 2, 3


class _FullJudge(TeamJudge):
    """Every rule on every tick (no short cut)."""

    def _quiet(self, pd, pa, defender_in) -> bool:  # type: ignore[no-untyped-def, override]
        return False


def _same(a: TeamVerdict, b: TeamVerdict) -> bool:
    def records(v: TeamVerdict) -> list[tuple[object, ...]]:
        out = [(o.intruder, o.defender, o.record.event, o.record.t_s) for o in v.out]
        out += [(i, rec.event, rec.t_s) for i, rec in v.based]
        return out

    return a.over == b.over and records(a) == records(b)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), lost_at=st.integers(0, 40))
def test_the_quiet_short_cut_gives_the_full_verdict(seed: int, lost_at: int) -> None:
    rng = np.random.default_rng(seed)
    fast, full = TeamJudge(S, N, M), _FullJudge(S, N, M)
    opponent, target = [0, 1, 0], [0, 1]
    # random walks: the intruders run in from 10.5-13 m, the defenders come down from the top at random
    # azimuths (some reach the base, some capture there); the time limit ends the rest
    r = rng.uniform(10.5, 13.0, M)
    b = rng.uniform(-np.pi, np.pi, M)
    elev = rng.uniform(0.2, 1.2, N)
    azim = rng.uniform(-np.pi, np.pi, N)
    quiet = full_rules = 0
    for tick in range(80):
        t = 0.05 * (tick + 1)
        r -= rng.uniform(0.0, 0.08, M)
        b += rng.normal(0.0, 0.02, M)
        elev = np.maximum(elev - rng.uniform(0.0, 0.05, N), -0.01)
        azim += rng.normal(0.0, 0.02, N)
        pd = [
            np.array([10 * np.cos(e) * np.cos(a), 10 * np.cos(e) * np.sin(a), max(10 * np.sin(e), 0.0)])
            for e, a in zip(elev, azim, strict=True)
        ]
        pa = [np.array([ri * np.cos(bi), ri * np.sin(bi), 0.0]) for ri, bi in zip(r, b, strict=True)]
        defender_in = [True, tick < lost_at]
        v_fast = fast.check(t, pd, pa, opponent=opponent, target=target, defender_in=defender_in)
        v_full = full.check(t, pd, pa, opponent=opponent, target=target, defender_in=defender_in)
        assert _same(v_fast, v_full), (tick, v_fast, v_full)
        assert fast.intruder_in == full.intruder_in
        assert [None if b is None else b.t_s for b in fast.base_records] == [
            None if b is None else b.t_s for b in full.base_records
        ]
        assert fast._prev is not None and full._prev is not None and fast._prev[0] == full._prev[0]
        if v_fast is QUIET:
            quiet += 1
        else:
            full_rules += 1
        if v_full.over:
            break
    assert quiet > 0 and full_rules > 0  # both ways were taken
