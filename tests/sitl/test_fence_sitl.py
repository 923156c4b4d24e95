"""The game's fence on real autopilots (issue 26): ArduPilot Copter + Rover SITL, PX4 SIH quad + rover.

- Round trip: each vehicle carries a fence of its own before the game (a 300 m inclusion circle, set by a
  second ground station); the runner uploads the game's, reads it back equal, and afterwards the second
  station reads back the vehicle's own fence and every parameter the game changed as they were before.
- A second client pushes the defender mid-game: the vehicle stays within the fence radius + 10 m and the
  runner says how the game ended (see each test).
- The runner killed with -9 mid-game, the fence on: a second client's GUIDED target 100 m outside never
  takes the copter out of the fence.
"""

from __future__ import annotations

import json
import os
import signal
import time

import pytest

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.missions import fence_circle, same_items
from tests.sitl.flight import (
    Watcher,
    drain,
    kill_group,
    start_cli,
    start_pair,
    wait_for_line,
    write_long_scenario,
)
from tests.sitl.takeover import DEMO

pytestmark = [pytest.mark.sitl, pytest.mark.slow, pytest.mark.timeout(900)]
OWN_FENCE_M = 300.0
BREACH_WORDS = {"ardupilot": ("FENCE_STATUS breach (boundary", "fence breached"), "px4": ("Geofence: ",)}
HOLD = {"ardupilot": "HOLD", "px4": "AUTO.LOITER"}


def _build(request, autopilot: str):
    return request.getfixturevalue("ardupilot_build" if autopilot == "ardupilot" else "px4_build")


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_fence_round_trip_uploaded_read_back_and_restored(autopilot, request, sitl_procs, tmp_path):
    s, d, a = start_pair(autopilot, _build(request, autopilot), sitl_procs, DEMO, speedup=1.0)
    center = GeoOrigin(*s.center)
    watchers = [Watcher(p.second_endpoint, center) for p in (d, a)]
    before = []
    try:
        for w in watchers:
            w.connect()
            deadline = time.monotonic() + 90
            while w.link.global_pos is None and time.monotonic() < deadline:
                w.link.wait(0.1)
            assert w.link.global_pos is not None, "no GLOBAL_POSITION_INT from the vehicle"
            lat, lon, _ = w.link.global_pos
            w.link.upload_mission([fence_circle(lat, lon, OWN_FENCE_M)])
            names = w.fence_and_speed_params(s.fence_action)
            before.append((w.fence(), w.params(names)))
        out = tmp_path / "r.json"
        proc = start_cli("play", DEMO, "--defender", d.url, "--intruder", a.url, "--json", str(out))
        try:
            stdout, stderr = proc.communicate(timeout=400)
        finally:
            kill_group(proc)
        result = json.loads(out.read_text())
        assert proc.returncode == 0, (result.get("error"), stdout[-3000:], stderr[-3000:])
        assert result["terminal_event"] == "breach"
        texts = [e["text"] for e in result["events"]]
        for role in ("defender", "intruder"):
            assert any(t.startswith(f"{role}: fence on the autopilot: FENCE_CIRCLE_INCLUSION r=45 m")
                       and "read back equal (1 item of its own saved)" in t for t in texts), role  # fmt: skip
            assert f"{role}: fence restored: 1 item, read back equal" in texts, role
            assert any(t.startswith(f"{role}: parameters restored and read back") for t in texts), role
        for w, (fence0, params0) in zip(watchers, before, strict=True):
            fence1, params1 = w.fence(), w.params(list(params0))
            assert len(fence0) == 1 and fence0[0].param1 == pytest.approx(OWN_FENCE_M)
            assert same_items(fence1, fence0), (fence0, fence1)
            assert params1 == params0
    finally:
        for w in watchers:
            w.link.close()


@pytest.mark.parametrize(
    ("autopilot", "push"), [("ardupilot", "position"), ("ardupilot", "velocity"), ("px4", "position")]
)
def test_a_second_client_pushing_the_defender_out_mid_game(autopilot, push, request, sitl_procs, tmp_path):
    """1 s into the game a second client streams the defender a target at 50 Hz (the runner's at 20 Hz).

    ``position`` 100 m outside the fence: ArduCopter refuses it (ModeGuided::set_destination checks every
    GUIDED target against its fence), so the copter never moves out and the game goes on to its own end;
    PX4 follows it in OFFBOARD until its geofence fires (GF_ACTION land: hold, then land) and the runner ends
    the game with ``fence_breached``. ``velocity`` north, ArduCopter's fence avoidance off (AVOID_ENABLE 0,
    else AC_Avoid stops it at the fence: see the next test): it crosses, its fence action (FENCE_ACTION 2,
    land) fires and the runner ends the game with ``fence_breached``.
    """
    scenario = write_long_scenario(tmp_path)
    params = {"AVOID_ENABLE": 0.0} if push == "velocity" else None
    s, d, a = start_pair(autopilot, _build(request, autopilot), sitl_procs, scenario, speedup=1.0,
                         defender_params=params)  # fmt: skip
    fence_r = s.fence_radius
    out = tmp_path / "r.json"
    seen: list[str] = []
    with Watcher(d.second_endpoint, GeoOrigin(*s.center)) as rogue:
        rogue.connect()
        proc = start_cli("play", str(scenario), "--defender", d.url, "--intruder", a.url, "--json", str(out))
        try:
            assert wait_for_line(proc, "game start", seen), "".join(seen)
            drain(proc, seen)
            rogue.start()
            time.sleep(1.0)
            if push == "position":
                rogue.push_position_north(fence_r + 100.0)
            else:
                rogue.push_velocity_north(3.0)
            t_push = time.monotonic()
            proc.wait(300)
            t_exit = time.monotonic()
            time.sleep(10.0)  # the autopilot's own action goes on after the runner left
        finally:
            rogue.stop()
            kill_group(proc)
    result = json.loads(out.read_text())
    print(f"{autopilot} {push}: max distance {rogue.max_m:.1f} m (fence {fence_r:g} m), modes {rogue.modes}, "
          f"exit {proc.returncode} {t_exit - t_push:.1f} s after the push, {result['terminal_event']}")  # fmt: skip
    assert rogue.max_m <= fence_r + 10.0, (rogue.max_m, rogue.modes)
    events = result["events"]
    texts = [e["text"] for e in events]
    if autopilot == "ardupilot" and push == "position":
        # never out: every target is dropped; the game goes on under the runner and ends as games end
        assert rogue.max_m < fence_r, rogue.max_m
        assert proc.returncode == 0 and result["terminal_event"] == "breach", result.get("error")
        return
    assert proc.returncode == 1, "".join(seen)
    assert result["terminal_event"] == "fence_breached", result.get("error")
    # the autopilot's words: ArduCopter's FENCE_STATUS (it comes before its "Polygon fence breached"), PX4's
    # "Geofence: ..."; the runner's verdict within 2 s of the breach text (ArduCopter's may come after it)
    assert result["error"].startswith("defender: the autopilot reports a fence breach: ")
    assert any(w in result["error"] for w in BREACH_WORDS[autopilot]), result["error"]
    t_said = next(e["t_s"] for e in events if e["text"].startswith("defender says: ")
                  and any(w in e["text"] for w in BREACH_WORDS[autopilot]))  # fmt: skip
    t_end = next(e["t_s"] for e in events if e["level"] == "error")
    print(f"{autopilot}: fence_breached {t_end - t_said:+.2f} s from the autopilot's breach text")
    assert t_end - t_said <= 2.0, (t_said, t_end)
    assert f"intruder: holding in {HOLD[autopilot]}" in texts
    assert not any(t.startswith("defender: holding") for t in texts)  # left to its autopilot
    land = "LAND" if autopilot == "ardupilot" else "AUTO.LAND"
    assert rogue.modes[-1] == land, rogue.modes  # its own action, carried out untouched


def test_a_runner_killed_mid_game_leaves_the_copter_inside_its_fence(ardupilot_build, sitl_procs, tmp_path):
    scenario = write_long_scenario(tmp_path)
    s, d, a = start_pair("ardupilot", ardupilot_build, sitl_procs, scenario, speedup=1.0)
    fence_r = s.fence_radius
    seen: list[str] = []
    with Watcher(d.second_endpoint, GeoOrigin(*s.center)) as rogue:
        rogue.connect()
        proc = start_cli("play", str(scenario), "--defender", d.url, "--intruder", a.url)
        try:
            assert wait_for_line(proc, "game start", seen), "".join(seen)
            drain(proc, seen)
            time.sleep(2.0)
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
            rogue.start()
            time.sleep(1.0)
            rogue.push_position_north(fence_r + 100.0)
            time.sleep(30.0)  # at the speed cap (1.6 m/s) that would be 48 m
            pushed_pos_m = rogue.max_m
            rogue.push_velocity_north(1.6)  # and a velocity (AC_Avoid stops it at the fence)
            time.sleep(30.0)
        finally:
            rogue.stop()
            kill_group(proc)
    print(f"runner killed: max distance {rogue.max_m:.1f} m (position push {pushed_pos_m:.1f} m), fence "
          f"{fence_r:g} m, modes {rogue.modes}")  # fmt: skip
    assert rogue.max_m <= fence_r, (rogue.max_m, rogue.modes)
