"""Teams on real SITL (PMAV_ARDUPILOT_SITL / PMAV_PX4_SITL): 2 v 2, one instance per player, realtime.

ArduPilot: two Copters and two Rovers (``-I N`` instances, system ids 1-4); PX4: two SIH quads and two
ackermann rovers. The game must complete with every vehicle held at the end and the captures of
perimeter-sim's game of the same scenario (in lockstep, the same flavour).
"""

from __future__ import annotations

import pytest

from mission.bench.team_loop import team_scenario
from perimeter_mav.runner.team_games import run_team_sim_game, run_team_sitl_game

pytestmark = [pytest.mark.sitl, pytest.mark.slow]


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_two_v_two_on_real_sitl_completes_held_with_the_sims_captures(autopilot, request):
    build = request.getfixturevalue("ardupilot_build" if autopilot == "ardupilot" else "px4_build")
    ts = team_scenario(2, 2)
    lines: list[str] = []
    r = run_team_sitl_game(ts, autopilot=autopilot, sitl_dir=build.root, speedup=1.0, log=lines.append)
    assert r.error is None, r.error
    assert r.captures + r.breaches == 2 and r.lost == 0
    hold = {"defender": "BRAKE" if autopilot == "ardupilot" else "AUTO.LOITER",
            "intruder": "HOLD" if autopilot == "ardupilot" else "AUTO.LOITER"}  # fmt: skip
    for p in r.players:
        assert any(ln.endswith(f"{p.name}: holding in {hold[p.role]}") for ln in lines), p.name
    # no failsafe on the way: PX4 left OFFBOARD for one ("Failsafe activated", a return) while the holds
    # before its own took their time, before those not held yet were streamed at their hold points
    assert not [ln for ln in lines if "Failsafe" in ln]
    sim = run_team_sim_game(ts, autopilot=autopilot, log=lambda _m: None)
    assert sim.error is None, sim.error
    game = "\n".join(
        ln for ln in lines if "game start" in ln or "capture" in ln or "breach" in ln or " -> " in ln
    )
    assert (r.captures, r.breaches) == (sim.captures, sim.breaches), game
    assert {p.name: p.terminal_event for p in r.players if p.role == "intruder"} == {
        p.name: p.terminal_event for p in sim.players if p.role == "intruder"
    }
