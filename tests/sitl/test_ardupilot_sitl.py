"""The runner against real ArduPilot SITL: ArduCopter defender, Rover intruder (PMAV_ARDUPILOT_SITL).

Each game starts both SITL instances itself, so the runner always meets autopilots that are still booting
(EKF and GPS settle in about 40 s of sim time): it must wait, then play. Bars from issue "Fly real
autopilots": same winner and terminal event as first order, t_final at most 3 s later.
"""

from __future__ import annotations

import pytest

from perimeter_mav.runner.demo import home_arg, play_on_links, start_homes
from perimeter_mav.runner.sitl import free_instance, free_udp_port, start_ardupilot
from perimeter_mav.scenario import load_scenario
from tests.sitl.takeover import DEMO, pilot_takes_over

pytestmark = [pytest.mark.sitl, pytest.mark.slow]


def _start_pair(build, procs, speedup: float, *, serial0_port: int | None = None):
    s = load_scenario(DEMO)
    d_home, a_home = start_homes(s)
    n = free_instance()
    d = start_ardupilot(
        "defender",
        build,
        vehicle="copter",
        instance=n,
        home=home_arg(d_home),
        speedup=speedup,
        sysid=1,
        serial0_port=serial0_port,
    )
    procs.append(d)
    a = start_ardupilot(
        "intruder",
        build,
        vehicle="rover",
        instance=free_instance(n + 1),
        home=home_arg(a_home),
        speedup=speedup,
        sysid=2,
    )
    procs.append(a)
    return s, d, a


def _check(result: dict) -> None:
    fo = result["first_order"]
    assert result.get("error") is None, result.get("error")
    assert result["winner"] == fo["winner"] == "intruder"
    assert result["terminal_event"] == fo["terminal_event"] == "breach"
    assert result["t_final_s"] - fo["t_final_s"] <= 3.0, (result["t_final_s"], fo["t_final_s"])
    texts = [e["text"] for e in result["events"]]
    assert any("waiting for the autopilot to be ready" in t for t in texts)  # it met a booting SITL
    assert any(t.startswith("defender says: ") for t in texts)  # the autopilot's own words are logged


@pytest.mark.parametrize("speedup", [1.0, 5.0])
def test_demo_scenario_on_ardupilot_sitl(ardupilot_build, sitl_procs, speedup):
    s, d, a = _start_pair(ardupilot_build, sitl_procs, speedup)
    result = play_on_links(s, d.url, a.url, lockstep=False, log=lambda _m: None).to_json()
    _check(result)
    # the loop followed the vehicles' clock: game time over wall time is the speed-up
    assert result["loop"]["realtime_factor"] == pytest.approx(speedup, rel=0.15)


@pytest.mark.parametrize(("action", "event"), [("disarm", "vehicle_disarmed"), ("rtl", "mode_changed")])
def test_pilot_disarm_or_rtl_on_serial1_ends_the_game(ardupilot_build, sitl_procs, tmp_path, action, event):
    _, d, a = _start_pair(ardupilot_build, sitl_procs, 5.0)
    (rc, result), reaction_wall_s = pilot_takes_over(d, a, tmp_path / "r.json", action, "RTL")  # SERIAL1
    assert rc == 1
    assert result["terminal_event"] == event, result.get("error")
    assert result["error"].startswith("defender:")
    if action == "rtl":
        assert "RTL" in result["error"]
    texts = [e["text"] for e in result["events"]]
    assert "intruder: holding in HOLD" in texts
    assert reaction_wall_s < 15.0  # ended promptly (hold of the intruder and the result included)


def test_lost_takeoff_ack_on_ardupilot_sitl(ardupilot_build, sitl_procs, fault_proxy):
    # SITL sends to the proxy, the proxy to the runner: "up" is SITL -> runner here
    runner_port, sitl_port = free_udp_port(), free_udp_port()
    proxy = fault_proxy(
        runner_port, "--listen", f"127.0.0.1:{sitl_port}", "--drop", "up:COMMAND_ACK:command=22:1"
    )
    s, _, a = _start_pair(ardupilot_build, sitl_procs, 5.0, serial0_port=sitl_port)
    result = play_on_links(
        s, f"udpin:127.0.0.1:{runner_port}", a.url, lockstep=False, log=lambda _m: None
    ).to_json()
    counters = proxy.stop()
    assert counters["up"]["targeted"] == 1
    _check(result)
    # the retry reaches ArduCopter either still spooling up (it accepts a second NAV_TAKEOFF then) or
    # already climbing (it refuses it, and the climb itself tells the runner the takeoff worked)
    judged = [e for e in result["events"] if "ACK was lost" in e["text"]]
    assert all("takeoff" in e["text"] for e in judged)
