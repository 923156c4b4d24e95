"""Vehicle reuse: a lockstep perimeter-sim reset over MAVLink gives, bit for bit, a fresh process's game.

One pool plays a different game first, then the game under test; its result must equal the same game on
freshly started processes in every outcome field, the loop's tick count and every event.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from mission.experiments.simrun import VariationModel, apply_variation, draw_variation, run_sim_varied
from perimeter_mav.runner.processes import SimPool
from perimeter_mav.scenario import from_mapping

pytestmark = pytest.mark.loopback

SMALL = {"game": {"R_m": 3.0, "r0_over_R": 2.0}, "defender": {"takeoff_altitude_m": 2.0}}
OUTCOME = ("winner", "terminal_event", "t_final_s", "l_d_over_R", "defender_final_g_m", "intruder_final_g_m")


def _run(seed: int, pool: SimPool | None, **kw):
    s = from_mapping(SMALL)
    v = draw_variation(seed, VariationModel())
    return run_sim_varied(apply_variation(s, v), v, pool=pool, **kw)


@pytest.mark.parametrize(
    "kw",
    [
        {},
        pytest.param({"wind": "steady=1,0.5,0;turb=light"}, marks=pytest.mark.extended),
        pytest.param({"fdm": "jsbsim"}, marks=pytest.mark.extended),
    ],
    ids=["native", "wind", "jsbsim"],
)
def test_reset_vehicles_give_the_fresh_result_bit_for_bit(kw):
    fresh = _run(7, None, **kw)
    assert fresh.error is None, fresh.error
    with SimPool() as pool:
        first = _run(3, pool, **kw)  # another seed: other homes, other motor tolerances, other wind
        reused = _run(7, pool, **kw)
        assert pool.started == 1 and pool.reused == 1
    assert first.error is None and first.t_final_s != fresh.t_final_s
    a, b = fresh.to_json(), reused.to_json()
    for key in OUTCOME:
        assert a[key] == b[key], key
    assert a["loop"]["ticks"] == b["loop"]["ticks"]
    assert [(e["t_s"], e["text"]) for e in a["events"]] == [(e["t_s"], e["text"]) for e in b["events"]]


def test_reset_is_lockstep_only_and_checks_its_arguments(start_sim, lockstep_link):
    rt = start_sim("--speedup", "1")
    link = lockstep_link(rt.port)
    ack, msgs = link.command(0, 0)  # warm the socket
    link.send(
        mav.MAVLink_command_int_message(1, 1, 0, 31011, 0, 0, 0, 0, 1, 1, -353632610, 1491652300, 584.0)
    )
    ack = [m for m in link.recv_all(lambda m: m.get_type() == "COMMAND_ACK" and m.command == 31011)][-1]
    assert ack.result == mav.MAV_RESULT_DENIED  # realtime: refused
    ls = start_sim("--lockstep")
    link = lockstep_link(ls.port)
    link.send(mav.MAVLink_command_int_message(1, 1, 0, 31011, 0, 0, 0, 0, -1, 1, 0, 0, 0.0))
    ack = [m for m in link.recv_all(lambda m: m.get_type() == "COMMAND_ACK" and m.command == 31011)][-1]
    assert ack.result == mav.MAV_RESULT_DENIED  # seed -1: refused, the vehicle keeps running
    link.advance(1.0)
    link.send(mav.MAVLink_command_int_message(1, 1, 0, 31011, 0, 0, 90, 5, 1, 1, 473977420, 85455940, 488.0))
    ack = [m for m in link.recv_all(lambda m: m.get_type() == "COMMAND_ACK" and m.command == 31011)][-1]
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    msgs = link.advance(1.0)  # a new link after the reset: time starts again at 0
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    gpos = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"][-1]
    assert hb and gpos.time_boot_ms == 1000
    assert abs(gpos.lat - 473977420) < 5 and abs(gpos.lon - 85455940) < 5
    assert abs(gpos.hdg / 100.0 - 90.0) < 1.0
