"""The runner's rules, each in isolation, on in-memory vehicles (tests/unit/runner/fakelink.py): no processes.

Start procedure (readiness, waves, no setpoint during an ArduCopter climb, PX4's stream before OFFBOARD),
judged commands, supervision (a pilot's mode change, a disarm), parameters set for the game and restored,
the timeouts' words. tests/loopback flies the same rules end to end on perimeter-sim processes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
import pytest

from perimeter_mav.records import GameResult
from perimeter_mav.runner.actuation import Fence, FenceError
from perimeter_mav.runner.demo import start_homes
from perimeter_mav.runner.game_runner import GameRunner
from perimeter_mav.runner.session import ARM_RETRY_S
from perimeter_mav.scenario import load_scenario

from .fakelink import FakeLink, Faults

DEMO = load_scenario("mission/demo.toml")


@dataclass
class Game:
    result: GameResult
    defender: FakeLink
    intruder: FakeLink
    texts: list[str]


def play(
    scenario=DEMO,
    *,
    defender_faults=None,
    intruder_faults=None,
    autopilot="ardupilot",
    intruder_home=None,
    preflight=True,
):
    d_home, a_home = start_homes(scenario)
    a_home = intruder_home or a_home
    d = FakeLink("defender", kind="copter", home=d_home, sysid=1, faults=defender_faults, autopilot=autopilot)
    a = FakeLink("intruder", kind="rover", home=a_home, sysid=2, faults=intruder_faults, autopilot=autopilot)
    lines: list[str] = []
    try:
        result = GameRunner(scenario, d, a, lockstep=True, log=lines.append, preflight=preflight).run()
    finally:
        d.close()
        a.close()
    return Game(result, d, a, [e.text for e in result.events])


def test_a_game_on_instant_vehicles_is_the_first_order_game_one_tick_late():
    g = play()
    fo = g.result.first_order
    assert g.result.error is None
    assert (
        (g.result.winner, g.result.terminal_event) == (fo.winner, fo.terminal_event) == ("intruder", "breach")
    )
    # the vehicles follow their commands at once; the loop acts on states one period old
    assert abs(g.result.t_final_s - fo.t_final_s) < 2 * DEMO.dt_s
    assert g.result.l_d_over_R == pytest.approx(fo.l_d_over_R, abs=0.02)
    assert g.texts.index("game start") < g.texts.index(
        next(t for t in g.texts if t.startswith("terminal event"))
    )
    assert "defender: holding in BRAKE" in g.texts and "intruder: holding in HOLD" in g.texts


def test_the_defender_is_prepared_before_the_intruder_and_gets_no_setpoint_in_its_climb():
    g = play()
    assert g.result.error is None
    takeoff_ms = next(t for t, what in g.defender.commands if what == "takeoff")
    assert min(t for t, _ in g.intruder.commands) >= takeoff_ms  # waves: the defender's sequence first
    climbed_ms = next(t for t, pos, vel in g.defender.setpoints)
    assert climbed_ms > takeoff_ms and g.defender.takeoffs_cancelled == 0
    assert g.texts.index("defender: armed in GUIDED") < g.texts.index("intruder: armed in GUIDED")
    climb = next(t for t in g.texts if t.startswith("defender: climb done at"))
    assert float(climb.split()[-2]) >= DEMO.takeoff_altitude_m - 0.3


def test_px4_accepts_offboard_because_setpoints_stream_first():
    g = play(autopilot="px4")
    assert g.result.error is None, g.result.error
    first_setpoint_ms = min(t for t, _, _ in g.defender.setpoints)
    mode_ms = next(t for t, what in g.defender.commands if what == "mode")
    assert mode_ms - first_setpoint_ms >= 900  # one second of setpoints before OFFBOARD
    assert g.result.terminal_event == "breach"
    assert "intruder: holding in AUTO.LOITER" in g.texts


def test_a_lost_ack_is_judged_by_the_vehicle_state():
    g = play(defender_faults=Faults(lose_ack={"arm"}))
    assert g.result.error is None and g.result.terminal_event == "breach"
    assert any(t.startswith("defender: arming:") and "its ACK was lost" in t for t in g.texts)
    assert next(e for e in g.result.events if "its ACK was lost" in e.text).level == "warning"


def test_a_refused_arm_aborts_and_names_it():
    g = play(intruder_faults=Faults(refuse={"arm"}))
    assert g.result.terminal_event == "aborted"
    assert "intruder" in g.result.error and "arm" in g.result.error
    assert not g.intruder.armed and "defender: holding in BRAKE" in g.texts


def test_arming_rejected_for_now_is_asked_again_and_the_game_plays():
    # PX4 after boot: TEMPORARILY_REJECTED ("retrying later should work") while its health checks settle
    g = play(intruder_faults=Faults(arm_rejected_until_ms=6_000))
    assert g.result.error is None and g.result.terminal_event == "breach"
    again = [
        e for e in g.result.events if e.text.startswith("intruder: arming:") and "asking again" in e.text
    ]
    assert again and all(e.level == "warning" for e in again)
    assert "Resolve system health failures first" in again[0].text
    asked_ms = [t for t, what in g.intruder.commands if what == "arm"]
    assert len(asked_ms) >= 3 and asked_ms[0] < 6_000 <= asked_ms[-1]  # armed by asking again


def test_arming_rejected_for_good_ends_in_the_autopilots_words():
    g = play(intruder_faults=Faults(arm_rejected_until_ms=10**9))
    assert g.result.terminal_event == "aborted"
    assert "MAV_RESULT_TEMPORARILY_REJECTED" in g.result.error and "health failures" in g.result.error
    asked = [t for t, what in g.intruder.commands if what == "arm"]
    assert asked[-1] - asked[0] >= ARM_RETRY_S * 1000  # asked again for ARM_RETRY_S, then given up


def test_a_pilot_taking_over_mid_game_ends_it_and_the_other_vehicle_holds():
    t_ms = 12_000
    g = play(defender_faults=Faults(mode_at_ms=(t_ms, "LOITER")))
    assert g.result.event_times("game start")[0] < t_ms / 1000.0
    assert g.result.terminal_event == "mode_changed"
    assert "mode changed to LOITER without the runner asking (expected GUIDED)" in g.result.error
    assert "Mode changed to LOITER by the pilot" in g.result.error  # the autopilot's own last words
    assert "intruder: holding in HOLD" in g.texts
    assert not any(t.startswith("defender: holding") for t in g.texts)  # the pilot has it
    assert g.defender.mode == "LOITER"


def test_a_vehicle_that_disarms_mid_game_ends_it():
    g = play(intruder_faults=Faults(disarm_at_ms=12_000))
    assert g.result.terminal_event == "vehicle_disarmed"
    assert g.result.error.startswith("intruder: the vehicle disarmed itself")
    assert "defender: holding in BRAKE" in g.texts


def test_an_autopilot_that_never_gets_ready_times_out_with_its_reason():
    s = replace(DEMO, ready_timeout_s=3.0)
    g = play(s, defender_faults=Faults(ekf_never_ready=True))
    assert g.result.terminal_event == "preflight_failed"  # (and the preflight's lines say what fails)
    assert g.result.error.startswith("not ready to arm after 3 s: defender: EKF has no absolute position yet")
    assert any(t.startswith("preflight: defender   estimator         FAIL") for t in g.texts)
    assert any(t.startswith("defender: waiting for the autopilot to be ready") for t in g.texts)
    assert not any(t.startswith("intruder: waiting") for t in g.texts)
    assert g.defender.commands == [] or all(what != "arm" for _, what in g.defender.commands)


def test_a_vehicle_that_cannot_reach_its_start_times_out_saying_where_it_is():
    s = replace(DEMO, start_timeout_s=20.0)
    # (its home at the centre, not at its start point: the preflight would refuse it)
    g = play(s, intruder_faults=Faults(stuck=True), intruder_home=start_homes(DEMO)[0], preflight=False)
    assert g.result.terminal_event == "aborted"
    assert g.result.error.startswith("not at the start points within 20 s (defender [5.88, ")
    assert "intruder [0.0, 0.0, 0.0] -> [12.43, 15.67, 0.0]" in g.result.error


def test_a_copter_that_cannot_climb_times_out_saying_so():
    s = replace(DEMO, start_timeout_s=5.0)
    g = play(s, defender_faults=Faults(stuck=True))
    assert g.result.error.startswith("the defender did not finish the climb within 5 s")
    assert g.result.error.endswith("defender landed_state 1)")


def test_carrot_mode_caps_the_speeds_for_the_game_and_restores_them():
    s = replace(DEMO, command_mode="carrot", limit_speed=True, gcs_failsafe="land")
    g = play(s, intruder_faults=Faults(missing_params={"WP_SPEED"}))
    assert g.result.error is None  # the game reached its own end
    assert ("WPNAV_SPEED", 80.0) in g.defender.param_writes and (
        "FS_GCS_ENABLE",
        5.0,
    ) in g.defender.param_writes
    assert ("CRUISE_SPEED", 0.8) in g.intruder.param_writes
    # everything put back, the last change first, and a parameter the autopilot lacks is skipped
    assert g.defender.params["WPNAV_SPEED"] == 1000.0 and g.defender.params["FS_GCS_ENABLE"] == 0.0
    assert g.intruder.params["CRUISE_SPEED"] == 2.0 and g.intruder.params["FS_GCS_ENABLE"] == 0.0
    writes = g.defender.param_writes
    assert writes.index(("WPNAV_SPEED", 1000.0)) < writes.index(("FENCE_TYPE", 7.0)) == len(writes) - 1
    assert "intruder: speed limited to 0.8 m/s for the game (CRUISE_SPEED=0.8)" in g.texts


def test_the_fence_goes_on_both_autopilots_before_arming_and_comes_off_after():
    g = play()
    assert g.result.error is None and g.result.preflight is not None and g.result.preflight["ok"]
    for link in (g.defender, g.intruder):
        fence_at = next(t for t, what in link.commands if what == "fence")
        assert fence_at <= min(t for t, what in link.commands if what == "arm")  # uploaded before arming
        assert link.fence_items == []  # its own (none) back
        assert link.params["FENCE_ENABLE"] == 0.0
    assert ("FENCE_ENABLE", 1.0) in g.defender.param_writes and ("FENCE_TYPE", 5.0) in g.defender.param_writes
    assert ("FENCE_TYPE", 4.0) in g.intruder.param_writes  # a rover: the items, no ceiling
    assert "defender: fence restored: 0 items, read back equal" in g.texts
    # the speed caps of every game: twice the players' speeds, only ever lowered, restored
    assert ("WPNAV_SPEED", 160.0) in g.defender.param_writes and g.defender.params["WPNAV_SPEED"] == 1000.0
    assert not any(name == "WPNAV_SPEED_DN" for name, _ in g.defender.param_writes)  # 150 is below 160


def test_a_fence_breach_the_autopilot_reports_ends_the_game_and_leaves_it_to_the_autopilot():
    from perimeter_mav.link.vehicle_link import StatusText

    class Breaching(FakeLink):
        game_on = 0  # sim time (ms) of the first setpoint after its climb: the game has begun

        def _substep(self, dt_ms: int) -> None:
            if not self.game_on and len(self.setpoints) > 200:
                self.game_on = self.t_ms
            super()._substep(dt_ms)
            if (
                self.fence_breach_text is None
                and self.mode == "GUIDED"
                and self.game_on
                and self.t_ms > self.game_on + 2000
            ):
                self.fence_breach_text = StatusText(5, "Polygon fence breached", time.monotonic())
                self.say("Polygon fence breached", 5)
                self.mode = "LAND"

    d_home, a_home = start_homes(DEMO)
    d = Breaching("defender", kind="copter", home=d_home, sysid=1)
    a = FakeLink("intruder", kind="rover", home=a_home, sysid=2)
    try:
        result = GameRunner(
            replace(DEMO, max_game_time_s=300.0), d, a, lockstep=True, log=lambda _m: None
        ).run()
    finally:
        d.close()
        a.close()
    texts = [e.text for e in result.events]
    assert result.terminal_event == "fence_breached" and '"Polygon fence breached"' in result.error
    assert "intruder: holding in HOLD" in texts and not any(t.startswith("defender: holding") for t in texts)
    assert d.mode == "LAND" and d.fence_items  # left to its autopilot: the game's fence stays on it
    assert a.fence_items == [] and a.params["FENCE_ENABLE"] == 0.0


def test_the_fence_names_the_player_and_the_limits():
    fence = Fence(radius_m=45.0, altitude_m=15.0)
    fence.check("defender", np.array([30.0, 30.0, 5.0]))  # 42.4 m out: inside
    with pytest.raises(
        FenceError, match=r"intruder setpoint \[40.0, 30.0, 0.0\] is outside the fence \(radius 45 m"
    ):
        fence.check("intruder", np.array([40.0, 30.0, 0.0]))
    with pytest.raises(FenceError, match="altitude 15 m"):
        fence.check("defender", np.array([0.0, 0.0, 15.5]))
    with pytest.raises(FenceError):
        fence.check("defender", np.array([math.nan, 0.0, 0.0]))
