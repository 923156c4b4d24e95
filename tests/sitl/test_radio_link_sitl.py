"""The demo game on real ArduPilot SITL over a 57600-baud radio per vehicle (PMAV_ARDUPILOT_SITL).

Each vehicle's SERIAL0 sends to a fault proxy limited to 5760 B/s each way with a 4 kB queue
(``--baud 57600``, docs/radio-link.md), the proxy to the runner. At real time (x1: a radio carries bytes per
wall-clock second, and ArduPilot streams by its own clock) the game must come out as on an unlimited link,
and every 5 s window of the run must stay below 80 % of the radio each way.
"""

from __future__ import annotations

import pytest

from perimeter_mav.runner.demo import home_arg, play_on_links, start_homes
from perimeter_mav.runner.sitl import free_instance, free_udp_port, start_ardupilot
from perimeter_mav.scenario import load_scenario
from tests.sitl.takeover import DEMO

pytestmark = [pytest.mark.sitl, pytest.mark.slow]
RATE_BPS = 5760.0


def _game(build, procs, fault_proxy, *radio: str) -> tuple[dict, list[dict]]:
    s = load_scenario(DEMO)
    homes = start_homes(s)
    urls, proxies = [], []
    n = -1
    for (role, vehicle, sysid), home in zip(
        (("defender", "copter", 1), ("intruder", "rover", 2)), homes, strict=True
    ):
        runner_port, sitl_port = free_udp_port(), free_udp_port()
        if radio:  # SITL sends to the proxy, the proxy to the runner: "up" is SITL -> runner here
            proxies.append(fault_proxy(runner_port, "--listen", f"127.0.0.1:{sitl_port}", *radio))
        else:
            sitl_port = runner_port
        n = free_instance(n + 1)
        procs.append(
            start_ardupilot(
                role,
                build,
                vehicle=vehicle,  # type: ignore[arg-type]
                instance=n,
                home=home_arg(home),
                sysid=sysid,
                serial0_port=sitl_port,
            )
        )
        urls.append(f"udpin:127.0.0.1:{runner_port}")
    result = play_on_links(s, urls[0], urls[1], lockstep=False, log=lambda _m: None).to_json()
    counters = [p.stop() for p in proxies]
    for p in reversed(procs):
        p.stop()
    procs.clear()
    assert result.get("error") is None, (radio or "unlimited", result.get("error"), counters)
    return result, counters


def test_the_demo_game_on_ardupilot_sitl_over_a_57600_baud_radio(ardupilot_build, sitl_procs, fault_proxy):
    free, _ = _game(ardupilot_build, sitl_procs, fault_proxy)
    radio, counters = _game(ardupilot_build, sitl_procs, fault_proxy, "--baud", "57600")
    assert radio["winner"] == free["winner"] == "intruder"
    assert radio["terminal_event"] == free["terminal_event"] == "breach"
    assert radio["l_d_over_R"] == pytest.approx(free["l_d_over_R"], abs=0.02)
    for c in counters:
        for way in ("up", "down"):
            assert c[way]["rate_Bps"] == RATE_BPS and c[way]["overflowed"] == 0, c
            assert c[way]["in_Bps_max"] < 0.8 * RATE_BPS, c
