"""The result of a game played on vehicles: the team's record, and a one-vs-one game's own result.

:func:`team_result` makes the :class:`~perimeter_mav.records.TeamResult` of any game (the team command's
keys: ``captures``, ``breaches``, ``guaranteed_captures``, ``policy``, ``players``; with the vehicles' loop,
links and events, ``first_order`` the first-order team game of the same scenario, and the players whose
vehicles left the game). :func:`duel_result` makes a one-vs-one game's
:class:`~perimeter_mav.records.GameResult` (docs/runner.md, "Result JSON"), which carries the team record
beside its own keys.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.game.assignment import max_winning_matching
from perimeter_mav.game.payoff import pair_payoffs
from perimeter_mav.game.pointgame import l_d_over_R
from perimeter_mav.records import (
    GameEvent,
    GameResult,
    LinkSummary,
    LoopSummary,
    PlayerRecord,
    TeamResult,
    TerminalRecord,
    Vec3,
)
from perimeter_mav.runner.outcome import apply_outcome, first_order_reference, outcome_metrics
from perimeter_mav.runner.stats import LoopStats
from perimeter_mav.runner.team_judge import IntruderOut
from perimeter_mav.runner.team_loop import TeamOutcome, TeamPlayer
from perimeter_mav.scenario import Scenario
from perimeter_mav.team_play import first_order_team_result
from perimeter_mav.team_scenario import TeamScenario, team_from_scenario

FloatArray = NDArray[np.float64]


def _vec(v: object) -> Vec3 | None:
    if v is None:
        return None
    x, y, z = (float(c) for c in v)  # type: ignore[attr-defined]
    return (x, y, z)


@functools.lru_cache(maxsize=16)
def first_order_of(ts: TeamScenario) -> TeamResult:
    """The first-order team game of a scenario, played once per process (read-only).

    It is pure: an experiment's runs of one configuration share it (0.13 s for the demo's one-vs-one on the
    exact path).
    """
    return first_order_team_result(ts)


def _players(
    ts: TeamScenario,
    outcome: TeamOutcome | None,
    end_event: str,
    t_end: float,
    last: Mapping[str, Vec3 | None],
) -> list[PlayerRecord]:
    """Every player's record: how its game ended, where, against whom (``last``: where each one was last)."""
    dn = [p.name for p in ts.defenders]
    m = len(ts.intruders)
    guaranteed = {} if outcome is None else {k: i for i, k in outcome.guaranteed_pairs.items()}
    out = outcome.out if outcome is not None else [None] * m
    lost = {} if outcome is None else outcome.lost
    records = []
    for i, p in enumerate(ts.defenders):
        captured = tuple(
            ts.intruders[o.intruder].name
            for o in out
            if o is not None and o.defender == i and o.record.event == "capture"
        )
        event, t = (lost[p.name][2], lost[p.name][0]) if p.name in lost else (end_event, t_end)
        records.append(
            PlayerRecord(
                p.name, "defender", p.start_g_m, p.speed_mps, event, t, p.strategy, "quad", last.get(p.name),
                captured=captured,
            )
        )  # fmt: skip
    for k, p in enumerate(ts.intruders):
        o = out[k]
        if o is not None:
            event, t, final = o.record.event, o.record.t_s, _vec(o.record.intruder_pos_g_m)
        elif p.name in lost:
            event, t, final = lost[p.name][2], lost[p.name][0], last.get(p.name)
        else:
            event, t, final = end_event, t_end, last.get(p.name)
        by = o.defender if o is not None and o.record.event == "capture" else None
        l_d = None
        if o is not None and o.record.event == "breach" and o.defender is not None:
            l_d = l_d_over_R(o.record.defender_pos_g_m, o.record.intruder_pos_g_m)
        played = tuple(outcome.opponents[k]) if outcome is not None else ()
        note = None if p.name not in lost else f"its vehicle left the game: {lost[p.name][1]}"
        records.append(
            PlayerRecord(
                p.name, "intruder", p.start_g_m, p.speed_mps, event, t, p.strategy, p.vehicle, final,
                captured_by=None if by is None else dn[by], played_against=played, guaranteed=k in guaranteed,
                l_d_over_R=l_d, note=note,
            )
        )  # fmt: skip
    return records


def last_positions(players: Sequence[TeamPlayer]) -> dict[str, Vec3 | None]:
    """Where each player's vehicle was last seen, in the game frame."""
    out: dict[str, Vec3 | None] = {}
    for p in players:
        seen = p.session.link.local is not None and p.session.frame is not None
        out[p.name] = _vec(p.session.pos_g()) if seen else None
    return out


def team_result(
    ts: TeamScenario,
    outcome: TeamOutcome | None,
    failure: tuple[str, str] | None,
    *,
    loop: LoopSummary | None,
    t_game_s: float,
    events: Sequence[GameEvent],
    links: Mapping[str, LinkSummary],
    last: Mapping[str, Vec3 | None],
    where: Mapping[str, Any] | None = None,
) -> TeamResult:
    """The team record of a game on vehicles (module docstring); ``where``: its keys beside (``preflight``)."""
    out = [] if outcome is None else [o for o in outcome.out if o is not None]
    latest = max(out, key=lambda o: o.record.t_s, default=None)
    end_event = (
        failure[0] if failure is not None else (latest.record.event if latest is not None else "timeout")
    )
    t_end = outcome.t_final_s if outcome is not None else t_game_s
    captures = sum(o.record.event == "capture" for o in out)
    breaches = sum(o.record.event == "breach" for o in out)
    closest = None if outcome is None or math.isinf(outcome.min_separation_m) else outcome.min_separation_m
    winner = l_d = l_s = None
    if len(ts.defenders) == len(ts.intruders) == 1 and outcome is not None and outcome.out[0] is not None:
        winner, l_d, l_s = outcome_metrics(ts.base, outcome.out[0].record, outcome.base_records[0])
    return TeamResult(
        policy=ts.policy,
        captures=captures,
        breaches=breaches,
        guaranteed_captures=0 if outcome is None else len(outcome.guaranteed_pairs),
        players=tuple(_players(ts, outcome, end_event, t_end, last)),
        R_m=ts.R_m,
        terminal_event=end_event,
        t_final_s=t_end,
        scenario=ts.to_json(),
        timeouts=sum(o.record.event == "timeout" for o in out),
        events=tuple(events),
        switches=tuple(() if outcome is None else outcome.switches),
        first_order=first_order_of(ts),
        loop=loop,
        links=dict(links),
        error=None if failure is None else failure[1],
        lost=0 if outcome is None else len(outcome.lost),
        closest_defenders_m=closest,
        winner=winner if failure is None else None,
        l_d_over_R=l_d if failure is None else None,
        l_s_over_R=l_s if failure is None else None,
        where=dict(where or {}),
    )


def duel_result(
    ts: TeamScenario,
    team: TeamResult,
    outcome: TeamOutcome | None,
    failure: tuple[str, str] | None,
    *,
    lockstep: bool,
) -> GameResult:
    """A one-vs-one game's own result (the paper's game), with its team record beside."""
    s = ts.base
    result = GameResult(
        R_m=s.R_m,
        terminal_event="aborted",
        first_order=first_order_reference(s),
        scenario=s.to_json(),
        lockstep=lockstep,
        loop=team.loop if team.loop is not None else LoopStats().summary(),
        events=list(team.events),
        links=dict(team.links),
        team=team,
        preflight=team.where.get("preflight"),
    )
    if outcome is not None and outcome.out[0] is not None:
        apply_outcome(result, s, outcome.out[0].record, outcome.base_records[0])
    if failure is not None:  # interrupted / link lost / aborted: keep the reason
        result.terminal_event, result.error = failure
    return result


def duel_team_record(
    s: Scenario,
    terminal: TerminalRecord | None,
    base: TerminalRecord | None,
    start_g_m: tuple[FloatArray, FloatArray],
    *,
    loop: LoopSummary | None,
    t_game_s: float,
    events: Sequence[GameEvent],
    failure: tuple[str, str] | None,
) -> TeamResult:
    """The team record of a one-vs-one game judged elsewhere (a replay).

    ``terminal`` and ``base`` as the judge found them; ``start_g_m``: both players' positions at the start
    (for the matching's guarantee).
    """
    ts = team_from_scenario(s)
    d0, a0 = start_g_m
    pay = pair_payoffs(
        np.array([d0]),
        np.array([[a0[0], a0[1], 0.0]]),
        s.defender_speed_mps,
        s.intruder_speed_mps,
        s.R_m,
        nu=ts.nu,
    )
    outcome = TeamOutcome(
        out=[None if terminal is None else IntruderOut(0, terminal, 0)],
        base_records=[base],
        opponents=[["defender"]],
        guaranteed_pairs=max_winning_matching(pay),
        t_final_s=t_game_s if terminal is None else terminal.t_s,
    )
    last: dict[str, Vec3 | None] = {"defender": None, "intruder": None}
    if terminal is not None:
        last = {"defender": _vec(terminal.defender_pos_g_m), "intruder": _vec(terminal.intruder_pos_g_m)}
    return team_result(ts, outcome, failure, loop=loop, t_game_s=t_game_s, events=events, links={}, last=last)
