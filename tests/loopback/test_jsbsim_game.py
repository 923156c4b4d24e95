"""A whole game with the defender on the JSBSim flight-dynamics backend, beside the native one.

The two backends fly the same commanded manoeuvres to within 0.1 mm (tests/unit/sim_jsbsim), so the whole
game must come out the same to well within the game's own resolution: same winner and terminal event,
terminal time within two loop ticks (0.1 s), l_d / R within 0.01 (0.1 m of arc at R = 10 m).
"""

from __future__ import annotations

import pytest

from perimeter_mav.runner.demo import run_sim_game
from perimeter_mav.scenario import from_mapping

pytestmark = pytest.mark.loopback


def test_game_on_jsbsim_matches_native():
    s = from_mapping({"game": {"R_m": 5.0, "r0_over_R": 2.0}, "defender": {"takeoff_altitude_m": 2.0}})
    results = {
        fdm: run_sim_game(s, lockstep=True, log=lambda _m: None, defender_args=(f"--fdm={fdm}",)).to_json()
        for fdm in ("native", "jsbsim")
    }
    for fdm, r in results.items():
        assert r.get("error") is None, (fdm, r.get("error"))
        assert f"fdm={fdm}" in r["vehicles"]["defender"]
    native, jsb = results["native"], results["jsbsim"]
    assert jsb["winner"] == native["winner"] == native["first_order"]["winner"]
    assert jsb["terminal_event"] == native["terminal_event"]
    assert jsb["t_final_s"] == pytest.approx(native["t_final_s"], abs=0.1)
    assert jsb["l_d_over_R"] == pytest.approx(native["l_d_over_R"], abs=0.01)
