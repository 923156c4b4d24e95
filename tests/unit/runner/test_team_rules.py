"""The team runner's rules on in-memory vehicles (tests/unit/runner/fakelink.py): no processes.

Waves (every defender prepared side by side, then every intruder), a vehicle that leaves the game (its
intruders re-assigned, the result says so) or ends it (``on_vehicle_lost = "abort"``), the separation of two
defenders whose geodesics cross, one-vs-one as the special case. tests/loopback/test_team_game.py flies
teams end to end on perimeter-sim.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from perimeter_mav.records import TeamResult
from perimeter_mav.runner.team_games import team_homes
from perimeter_mav.runner.team_runner import FLOOR_OF_BASE_TOLERANCE, TeamRunner
from perimeter_mav.team_scenario import TeamScenario, team_from_mapping

from .fakelink import FakeLink, Faults

BASE = {
    "game": {"R_m": 10.0},
    "defender": {"speed_mps": 1.0, "takeoff_altitude_m": 2.0},
    "intruder": {"speed_mps": 1.0},
}


def team(defenders, intruders, **control):
    """A team scenario: defenders at (psi, phi), intruders at (psi, r), R = 10 m."""
    data = {
        **BASE,
        "control": control,
        "defenders": [
            {"name": f"d{i + 1}", "start_g_m": [10 * math.cos(ph) * math.cos(ps), 10 * math.cos(ph) * math.sin(ps), 10 * math.sin(ph)]}
            for i, (ps, ph) in enumerate(defenders)
        ],
        "intruders": [
            {"name": f"a{k + 1}", "start_g_m": [r * math.cos(ps), r * math.sin(ps), 0.0]} for k, (ps, r) in enumerate(intruders)
        ],
    }  # fmt: skip
    return team_from_mapping(data, source="<test>")


TickObserver = Callable[[float, list[np.ndarray]], None]


@dataclass
class Played:
    result: TeamResult
    links: dict[str, FakeLink]
    texts: list[str]
    closest_m: float


def play(
    ts: TeamScenario, faults: dict[str, Faults] | None = None, on_tick: TickObserver | None = None
) -> Played:
    """Play ``ts`` on fake links; ``on_tick(t_s, defenders' positions in G)`` sees every recorded tick."""
    homes = team_homes(ts)
    links = {
        p.name: FakeLink(p.name, kind="copter" if p.role == "defender" else "rover", home=homes[p.name], sysid=i + 1,
                         faults=(faults or {}).get(p.name))
        for i, p in enumerate(ts.players)
    }  # fmt: skip
    closest = [math.inf]
    try:
        runner = TeamRunner(ts, links, lockstep=True, log=lambda _m: None)
        original = runner.loop._record

        def record(t, pd, pa, commands):  # every tick: the closest two defenders still in the game
            playing = [pd[i] for i, p in enumerate(runner.defenders) if p.in_game]
            for a in range(len(playing)):
                for b in range(a + 1, len(playing)):
                    closest[0] = min(closest[0], float(np.linalg.norm(playing[a] - playing[b])))
            if on_tick is not None:
                on_tick(t, pd)
            original(t, pd, pa, commands)

        runner.loop._record = record
        result = runner.play()
    finally:
        for link in links.values():
            link.close()
    return Played(result, links, [e.text for e in result.events], closest[0])


THREE_V_THREE = team([(0.0, 0.6), (2.1, 0.6), (4.2, 0.6)], [(0.3, 25.0), (2.4, 25.0), (4.5, 25.0)])


def test_a_team_is_prepared_in_two_waves_side_by_side():
    g = play(THREE_V_THREE)
    assert g.result.error is None, g.result.error
    first = {name: min(t for t, _ in link.commands) for name, link in g.links.items()}
    takeoffs = [next(t for t, what in g.links[d].commands if what == "takeoff") for d in ("d1", "d2", "d3")]
    assert first["d1"] == first["d2"] == first["d3"]  # the defenders side by side
    assert first["a1"] == first["a2"] == first["a3"] >= max(takeoffs)  # then the intruders
    assert len({t for t in takeoffs}) == 1
    assert "all at start: d1 error" in next(t for t in g.texts if t.startswith("all at start"))


def test_the_team_game_ends_when_every_intruder_is_out_and_says_how():
    g = play(THREE_V_THREE)
    r = g.result
    assert r.captures + r.breaches == 3 and r.lost == 0
    assert [p.name for p in r.players] == ["d1", "d2", "d3", "a1", "a2", "a3"]
    for p in r.players:
        if p.role == "intruder":
            assert p.terminal_event in ("capture", "breach")
            assert (p.captured_by is not None) == (p.terminal_event == "capture")
    assert r.first_order is not None and r.first_order.guaranteed_captures == r.guaranteed_captures
    assert any(s.reason == "start" for s in r.switches)
    assert "d1: holding in BRAKE" in g.texts and "a3: holding in HOLD" in g.texts


def test_a_defender_that_disarms_leaves_the_game_and_its_intruder_is_played_by_another():
    first = play(THREE_V_THREE)
    victim = next(
        s.defender for s in first.result.switches if s.reason == "start" and s.to_intruder is not None
    )
    target = next(s.to_intruder for s in first.result.switches if s.defender == victim)
    start_s = next(e.t_s for e in first.result.events if e.text == "game start")
    g = play(THREE_V_THREE, {victim: Faults(disarm_at_ms=int((start_s + 2.0) * 1000))})
    r = g.result
    assert r.error is None and r.lost == 1
    p = r.player(victim)
    assert p.terminal_event == "vehicle_disarmed"
    assert any(t.startswith(f"{victim} is out of the game (vehicle_disarmed)") for t in g.texts)
    # the team changed: the assignment is made afresh among the two left (each keeps or takes an intruder)
    assert any("the assignment is made afresh without it" in t for t in g.texts)
    assert all(s.defender != victim for s in r.switches if s.t_s > p.t_s)
    # its intruder is taken by another defender (the matching keeps the pairs it wins, then frees one)
    took = [s for s in r.switches if s.to_intruder == target and s.defender != victim]
    assert took or r.player(target).t_s <= p.t_s
    assert all(s.t_s >= p.t_s for s in took)
    assert not any(t.startswith(f"{victim}: holding") for t in g.texts)  # a pilot may have it: left alone


def test_with_on_vehicle_lost_abort_a_lost_vehicle_ends_the_game():
    ts = team([(0.0, 0.6), (2.1, 0.6)], [(0.3, 25.0), (2.4, 25.0)], on_vehicle_lost="abort")
    start_s = next(e.t_s for e in play(ts).result.events if e.text == "game start")
    g = play(ts, {"a2": Faults(disarm_at_ms=int((start_s + 2.0) * 1000))})
    assert g.result.terminal_event == "vehicle_disarmed"
    assert g.result.error.startswith("a2: the vehicle disarmed itself")
    assert "d1: holding in BRAKE" in g.texts and "d2: holding in BRAKE" in g.texts


def test_two_defenders_whose_geodesics_cross_keep_the_separation():
    # d1 starts just east of d2; the matching sends each to the intruder on the other's side: they cross
    defenders, intruders = [(0.2, 0.5), (-0.2, 0.5)], [(-0.9, 16.0), (0.9, 16.0)]
    g = play(team(defenders, intruders, separation_m=2.0))
    assert g.result.error is None
    starts = {(s.defender, s.to_intruder) for s in g.result.switches if s.reason == "start"}
    assert starts == {("d1", "a1"), ("d2", "a2")}  # the crossing pairs
    assert g.closest_m >= 2.0, g.closest_m
    assert g.result.closest_defenders_m == pytest.approx(g.closest_m)
    # without the rule (separation_m = 0) the same game brings them within 1.3 m
    g0 = play(team(defenders, intruders, separation_m=0.0))
    assert g0.closest_m < 1.3


def test_one_v_one_from_a_team_file_is_the_one_vs_one_game():
    from perimeter_mav.runner.game_runner import GameRunner
    from perimeter_mav.runner.team_games import team_homes as homes_of
    from perimeter_mav.scenario import load_scenario

    s = load_scenario("mission/demo.toml")
    d = [s.R_m * math.cos(s.phi0_rad), 0.0, s.R_m * math.sin(s.phi0_rad)]
    a = [s.r0_m * math.cos(s.psi0_rad), s.r0_m * math.sin(s.psi0_rad), 0.0]
    ts = team_from_mapping(
        {
            "game": {"R_m": s.R_m, "nu": s.nu},
            "defender": {"speed_mps": s.defender_speed_mps},
            "intruder": {"speed_mps": s.intruder_speed_mps},
            "defenders": [{"name": "defender", "start_g_m": d}],
            "intruders": [{"name": "intruder", "start_g_m": a}],
        }
    )
    g = play(ts)
    h = homes_of(ts)
    fd = FakeLink("defender", kind="copter", home=h["defender"], sysid=1)
    fa = FakeLink("intruder", kind="rover", home=h["intruder"], sysid=2)
    try:
        duel = GameRunner(s, fd, fa, lockstep=True, log=lambda _m: None).run()
    finally:
        fd.close()
        fa.close()
    assert g.result.t_final_s == duel.t_final_s and g.result.l_d_over_R == duel.l_d_over_R
    assert g.result.winner == duel.winner == "intruder"


def test_a_defender_captures_plays_on_above_the_floor_and_captures_again():
    # one fast defender, two slow intruders on its side: it takes the one the matching gives it at the base,
    # plays on (never lower than its floor, so its autopilot does not land it) and takes the other there too
    data = {
        **BASE,
        "defender": {"speed_mps": 1.5, "takeoff_altitude_m": 2.0},
        "intruder": {"speed_mps": 0.3},
        "defenders": [{"name": "d1", "start_g_m": [10 * math.cos(0.6), 0.0, 10 * math.sin(0.6)]}],
        "intruders": [
            {"name": "a1", "start_g_m": [14 * math.cos(0.2), 14 * math.sin(0.2), 0.0]},
            {"name": "a2", "start_g_m": [22 * math.cos(-0.6), 22 * math.sin(-0.6), 0.0]},
        ],
    }
    ts = team_from_mapping(data, source="<test>")
    altitudes: list[tuple[float, float]] = []
    heights = lambda t, pd: altitudes.append((t, float(pd[0][2])))  # noqa: E731 -- the defender's height
    r = play(ts, on_tick=heights).result
    assert r.error is None, r.error
    a1, a2 = r.player("a1"), r.player("a2")
    assert a1.terminal_event == a2.terminal_event == "capture"
    assert a1.captured_by == a2.captured_by == "d1"
    assert r.captures == 2 and r.breaches == 0
    assert r.first_order is not None and r.first_order.captures == 2  # as the first-order team game says
    first, second = sorted((a1.t_s, a2.t_s))
    assert second > first + 2.0  # one after the other
    # after the first capture it played on above the ground (its floor), until the second
    between = [z for t, z in altitudes if first + 1.0 < t < second]
    floor_m = FLOOR_OF_BASE_TOLERANCE * ts.base.base_tolerance_m
    assert between and min(between) > 0.8 * floor_m, (min(between), floor_m)
