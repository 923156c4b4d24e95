"""``perimeter-mav preflight`` and ``play``'s preflight against perimeter-sim, each failing condition by a knob.

The knobs are the stacks' own (docs/sim-mavlink.md): ArduPilot SITL's SIM_GPS1_ENABLE and SIM_BATT_VOLTAGE,
PX4 SIH's SIM_GPS_USED and MAV_CMD_INJECT_FAILURE of the battery; a home elsewhere by ``--home``; a fence too
small by the scenario. Each fails with the check's line naming the value and the limit, and exit code 1; a
healthy pair passes; ``play`` refuses to arm on a failure unless ``--skip-preflight``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from importlib.resources import files
from pathlib import Path

import pytest

from perimeter_mav.link import VehicleLink
from perimeter_mav.mavwire import mavlink2 as M
from perimeter_mav.runner.demo import sim_homes
from perimeter_mav.runner.processes import sim_pair
from perimeter_mav.scenario import load_scenario

pytestmark = pytest.mark.loopback
REPO = Path(__file__).resolve().parents[2]
DEMO = str(files("mission") / "demo.toml")
FAR_HOME = "-35.361461,149.165230,584,0"  # 200 m north of the centre


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "perimeter_mav.cli", *args],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
    )


def _pair(autopilot: str, defender_extra: list[str]):
    d_home, a_home = sim_homes(load_scenario(DEMO))
    home = [] if any(a.startswith("--home") for a in defender_extra) else [f"--home={d_home}"]
    common = ["--autopilot", autopilot, "--lockstep"]
    return sim_pair(
        ["--vehicle", "quad", "--sysid", "1", *home, *common, *defender_extra],
        ["--vehicle", "rover", "--sysid", "2", f"--home={a_home}", *common],
    )


def _check(report: dict, vehicle: str, name: str) -> dict:
    return next(c for c in report["checks"] if c["vehicle"] == vehicle and c["check"] == name)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_a_healthy_pair_passes(tmp_path, autopilot):
    with _pair(autopilot, []) as (d, a):
        proc = _cli("preflight", DEMO, "--defender", d.url, "--intruder", a.url, "--lockstep", "--quiet",
                    "--json", str(tmp_path / "p.json"))  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads((tmp_path / "p.json").read_text())
    assert report["ok"] and report["vehicles"] == {"defender": d.url, "intruder": a.url}
    assert {c["check"] for c in report["checks"]} >= {
        "gps_fix", "satellites", "hdop", "estimator", "battery", "home", "parameters", "prearm",
        "failsafe_RC", "failsafe_GCS", "failsafe_battery", "fence_radius", "fence_ceiling",
    }  # fmt: skip
    params = _check(report, "defender", "parameters")["value"]
    fence = "FENCE_ALT_MAX 100 -> 15" if autopilot == "ardupilot" else "GF_MAX_VER_DIST 0 -> 15"
    assert fence in params and ("WPNAV_SPEED 1000 -> 160" in params or "MPC_XY_VEL_MAX 12 -> 1.6" in params)
    assert "preflight PASSED" in proc.stdout


@pytest.mark.parametrize(
    ("autopilot", "knob", "check", "words"),
    [
        ("ardupilot", ["--param", "SIM_GPS1_ENABLE=0"], "gps_fix", "no fix (fix type 1) (need >= 3"),
        ("px4", ["--param", "SIM_GPS_USED=3"], "gps_fix", "(need >= 3"),
        ("ardupilot", ["--param", "SIM_BATT_VOLTAGE=10.2"], "battery", "10.20 V"),
        ("px4", ["--home=" + FAR_HOME], "home", "199.7 m from where the scenario expects it"),
        ("ardupilot", ["--home=" + FAR_HOME], "home", "outside the fence"),
    ],
)
def test_each_failing_condition_fails_with_its_value_and_limit(autopilot, knob, check, words):
    with _pair(autopilot, knob) as (d, a):
        proc = _cli("preflight", DEMO, "--defender", d.url, "--intruder", a.url, "--lockstep", "--quiet")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("defender") and f" {check} " in ln)
    assert " FAIL " in line and words in line and "(" in line, line  # value, then the limit in brackets
    assert "preflight FAILED" in proc.stdout


def test_px4_battery_failure_injected_fails_the_battery_check():
    with _pair("px4", []) as (d, a):
        pilot = VehicleLink(d.url, name="pilot", source_system=254)
        try:
            pilot.connect(10.0, pump=lambda: pilot.advance(0.1))
            pilot.command_long(M.MAV_CMD_INJECT_FAILURE, (M.FAILURE_UNIT_SYSTEM_BATTERY, M.FAILURE_TYPE_OFF))
        finally:
            pilot.close()
        proc = _cli("preflight", DEMO, "--defender", d.url, "--intruder", a.url, "--lockstep", "--quiet")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("defender") and " battery " in ln)
    assert " FAIL " in line and "14.40 V, 0 %" in line and "BAT1_V_EMPTY 3.60 V x BAT1_N_CELLS 4" in line, (
        line
    )


def test_a_fence_too_small_for_the_hemisphere_fails(tmp_path):
    small = tmp_path / "small_fence.toml"
    small.write_text(Path(DEMO).read_text().replace("# fence_radius_m = 45.0", "fence_radius_m = 22.0"))
    with _pair("ardupilot", []) as (d, a):
        proc = _cli(
            "preflight", str(small), "--defender", d.url, "--intruder", a.url, "--lockstep", "--quiet"
        )
    assert proc.returncode == 1, proc.stdout + proc.stderr
    line = next(ln for ln in proc.stdout.splitlines() if " fence_radius " in ln)
    assert (
        line.startswith("game")
        and " FAIL " in line
        and "22 m about the centre" in line
        and "need >= 24.3 m" in line
    )


def test_play_refuses_to_arm_on_a_failure_unless_told(tmp_path):
    # a battery below BATT_LOW_VOLT fails the autopilot's own pre-arm checks too: play waits for it to be
    # ready (ready_timeout_s), then says what fails in the preflight's lines
    quick = tmp_path / "quick.toml"
    quick.write_text(Path(DEMO).read_text().replace("[control]\n", "[control]\nready_timeout_s = 5.0\n"))
    with _pair("ardupilot", ["--param", "SIM_BATT_VOLTAGE=10.2"]) as (d, a):
        out = tmp_path / "r.json"
        proc = _cli(
            "play",
            str(quick),
            "--defender",
            d.url,
            "--intruder",
            a.url,
            "--lockstep",
            "--quiet",
            "--json",
            str(out),
        )
        result = json.loads(out.read_text())
    assert proc.returncode == 1
    assert result["terminal_event"] == "preflight_failed" and "defender battery: 10.20 V" in result["error"]
    assert (
        "not ready to arm after 5 s" in result["error"]
        and "Battery 1 low voltage failsafe" in result["error"]
    )
    assert not result["preflight"]["ok"]
    assert not any("armed in" in e["text"] or "Arming motors" in e["text"] for e in result["events"])
    with _pair("ardupilot", ["--param", "BATT_LOW_VOLT=0"]) as (d, a):  # (no threshold: it would arm)
        out = tmp_path / "s.json"
        proc = _cli("play", DEMO, "--defender", d.url, "--intruder", a.url, "--lockstep", "--quiet",
                    "--skip-preflight", "--json", str(out))  # fmt: skip
        result = json.loads(out.read_text())
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "preflight" not in result
    assert any(
        e["text"].startswith("preflight skipped") and e["level"] == "warning" for e in result["events"]
    )


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    proc = _cli("preflight", DEMO, "--defender", "udpout:127.0.0.1:9")
    assert (
        proc.returncode == 2
        and "no vehicle for intruder: give --defender / --intruder URL" in proc.stderr
        and "Traceback" not in proc.stderr
    )
    proc = _cli("preflight", DEMO, "--defender", "udpout:127.0.0.1:9", "--intruder", "nope")
    assert proc.returncode == 2 and "endpoint 'nope'" in proc.stderr
    proc = _cli("preflight", DEMO, "--vehicle", "bob=udpout:127.0.0.1:9")
    assert proc.returncode == 2 and "no player 'bob'; the scenario's: defender, intruder" in proc.stderr
