"""The runner against real PX4 SITL with SIH: a quad defender, an ackermann rover intruder (PMAV_PX4_SITL).

Each game starts both instances itself (the runner meets autopilots that are still booting). Bars from
issue "Fly real autopilots": same winner and terminal event as first order, t_final at most 3 s later, and
l_d / R within 0.08 of what perimeter-sim's PX4 flavour gives for the same scenario.
"""

from __future__ import annotations

import pytest

from perimeter_mav.runner.demo import play_on_links, run_sim_game, start_homes
from perimeter_mav.runner.sitl import free_px4_instance, start_px4
from perimeter_mav.scenario import load_scenario
from tests.sitl.takeover import DEMO, pilot_takes_over

pytestmark = [pytest.mark.sitl, pytest.mark.slow]


def _start_pair(build, procs):
    s = load_scenario(DEMO)
    d_home, a_home = start_homes(s)
    n = free_px4_instance()
    procs.append(start_px4("defender", build, model="quad", instance=n, home=d_home))
    m = free_px4_instance(n + 1)
    procs.append(start_px4("intruder", build, model="rover", instance=m, home=a_home))
    return s, procs[-2], procs[-1]


def test_demo_scenario_on_px4_sih(px4_build, sitl_procs):
    s, d, a = _start_pair(px4_build, sitl_procs)
    result = play_on_links(s, d.url, a.url, lockstep=False, log=lambda _m: None).to_json()
    fo = result["first_order"]
    assert result.get("error") is None, result.get("error")
    assert result["winner"] == fo["winner"] == "intruder"
    assert result["terminal_event"] == fo["terminal_event"] == "breach"
    assert result["t_final_s"] - fo["t_final_s"] <= 3.0, (result["t_final_s"], fo["t_final_s"])
    texts = [e["text"] for e in result["events"]]
    # it waited for each PX4's own pre-arm verdict before arming (a booting PX4 keeps it waiting, with
    # "waiting for the autopilot to be ready" events; one that booted before the runner came does not)
    assert all(any(t.startswith(f"{role}: ready;") for t in texts) for role in ("defender", "intruder"))
    sim = run_sim_game(s, lockstep=True, autopilot="px4", log=lambda _m: None)
    assert sim.error is None, sim.error
    assert abs(result["l_d_over_R"] - sim.l_d_over_R) <= 0.08, (result["l_d_over_R"], sim.l_d_over_R)


@pytest.mark.parametrize(("action", "event"), [("disarm", "vehicle_disarmed"), ("rtl", "mode_changed")])
def test_pilot_disarm_or_rtl_on_the_gcs_link_ends_the_game(px4_build, sitl_procs, tmp_path, action, event):
    _, d, a = _start_pair(px4_build, sitl_procs)
    (rc, result), reaction_wall_s = pilot_takes_over(d, a, tmp_path / "r.json", action, "AUTO.RTL")
    assert rc == 1  # the pilot was on PX4's GCS link (18570 + N)
    assert result["terminal_event"] == event, result.get("error")
    assert result["error"].startswith("defender:")
    if action == "rtl":
        assert "AUTO.RTL" in result["error"]
    texts = [e["text"] for e in result["events"]]
    assert "intruder: holding in AUTO.LOITER" in texts
    assert reaction_wall_s < 15.0
