"""``perimeter-mav preflight`` on real ArduPilot SITL and PX4 SIH (issue 26): each failing condition by a knob.

The knobs are the stacks' own simulator parameters, set at run time by a second ground station (as a GPS
that drops out or a pack that sags would show): ArduPilot SIM_GPS1_ENABLE 0 and SIM_BATT_VOLTAGE under
BATT_LOW_VOLT; PX4 SIH SIM_GPS_USED 0 and MAV_CMD_INJECT_FAILURE of the battery (SYS_FAILURE_EN 1); a home
elsewhere by starting the defender 200 m north; a fence too small by the scenario. Each must fail with exit
code 1 and one line naming the value and the limit; the healthy pair passes (exit 0). One pair serves every
knob of a stack, in an order that leaves it healthy until the GPS goes: a SITL takes 40 s to boot.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.mavwire import mavlink2 as M
from tests.sitl.flight import Watcher, start_pair
from tests.sitl.takeover import DEMO, REPO

pytestmark = [pytest.mark.sitl, pytest.mark.slow, pytest.mark.timeout(900)]


def _scenario(
    tmp_path: Path, name: str, *, fence_radius_m: float | None = None, ready_s: float = 8.0
) -> Path:
    text = Path(DEMO).read_text().replace("[control]\n", f"[control]\nready_timeout_s = {ready_s:g}\n")
    if fence_radius_m is not None:
        text = text.replace("# fence_radius_m = 45.0", f"fence_radius_m = {fence_radius_m:g}")
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def _preflight(scenario: Path, d, a, out: Path) -> tuple[int, str, dict]:
    proc = subprocess.run(
        [sys.executable, "-m", "perimeter_mav.cli", "preflight", str(scenario), "--defender", d.url,
         "--intruder", a.url, "--json", str(out)],
        capture_output=True, text=True, cwd=REPO, timeout=300,
    )  # fmt: skip
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc.returncode, proc.stdout, json.loads(out.read_text())


def _failing_line(stdout: str, vehicle: str, check: str) -> str:
    """The report's line of that check (``VEHICLE  CHECK  FAIL  value (limit)``)."""
    return next(ln for ln in stdout.splitlines() if ln.split()[:3] == [vehicle, check, "FAIL"])


def _wait_param(w: Watcher, name: str, value: float) -> None:
    kept = w.link.set_param(name, value)
    assert kept == pytest.approx(value), (name, kept)


def _fails_with(tmp_path, scenario, d, a, vehicle, check, *words):
    rc, stdout, report = _preflight(scenario, d, a, tmp_path / f"{check}.json")
    line = _failing_line(stdout, vehicle, check)
    print(line)
    assert rc == 1 and not report["ok"], stdout
    assert all(w in line for w in words), line
    assert "preflight FAILED" in stdout


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_preflight_passes_healthy_and_fails_each_condition(autopilot, request, sitl_procs, tmp_path):
    build = request.getfixturevalue("ardupilot_build" if autopilot == "ardupilot" else "px4_build")
    healthy = _scenario(tmp_path, "healthy", ready_s=120.0)
    s, d, a = start_pair(autopilot, build, sitl_procs, healthy, speedup=1.0)
    rc, stdout, report = _preflight(healthy, d, a, tmp_path / "healthy.json")
    print("\n".join(stdout.splitlines()[-30:]))
    assert rc == 0 and report["ok"], stdout
    assert "preflight PASSED" in stdout
    # the fence too small for the hemisphere (and the start points): the game's own check
    small = _scenario(tmp_path, "small", fence_radius_m=22.0)
    _fails_with(tmp_path, small, d, a, "game", "fence_radius", "22 m about the centre", "need >= ")
    with Watcher(d.second_endpoint, GeoOrigin(*s.center)) as w:
        w.connect()
        quick = _scenario(tmp_path, "quick")
        if autopilot == "ardupilot":
            _wait_param(w, "BATT_LOW_VOLT", 10.5)
            _wait_param(w, "SIM_BATT_VOLTAGE", 10.2)
            time.sleep(3.0)
            _fails_with(tmp_path, quick, d, a, "defender", "battery", "10.2", "above BATT_LOW_VOLT 10.50 V")
            _wait_param(w, "SIM_BATT_VOLTAGE", 12.6)
            _wait_param(w, "BATT_LOW_VOLT", 0.0)
            _wait_param(w, "SIM_GPS1_ENABLE", 0.0)
        else:
            _wait_param(w, "SYS_FAILURE_EN", 1.0)
            w.link.command_long(M.MAV_CMD_INJECT_FAILURE, (M.FAILURE_UNIT_SYSTEM_BATTERY, M.FAILURE_TYPE_OFF))
            time.sleep(3.0)
            _fails_with(tmp_path, quick, d, a, "defender", "battery", "BAT1_V_EMPTY")
            w.link.command_long(M.MAV_CMD_INJECT_FAILURE, (M.FAILURE_UNIT_SYSTEM_BATTERY, M.FAILURE_TYPE_OK))
            _wait_param(w, "SIM_GPS_USED", 0.0)
        time.sleep(5.0)
        _fails_with(tmp_path, quick, d, a, "defender", "gps_fix", "need >= 3, a 3D fix")


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_preflight_fails_a_home_far_from_where_the_scenario_expects_it(
    autopilot, request, sitl_procs, tmp_path
):
    build = request.getfixturevalue("ardupilot_build" if autopilot == "ardupilot" else "px4_build")
    scenario = _scenario(tmp_path, "far", ready_s=120.0)
    lat, lon, alt = GeoOrigin(-35.363261, 149.165230, 584.0).from_ned([200.0, 0.0, 0.0])  # 200 m north
    _, d, a = start_pair(autopilot, build, sitl_procs, scenario, speedup=1.0, defender_home=(lat, lon, alt))
    _fails_with(tmp_path, scenario, d, a, "defender", "home", "m from where the scenario expects it",
                "outside the fence", "(within 10 m, inside the fence)")  # fmt: skip
