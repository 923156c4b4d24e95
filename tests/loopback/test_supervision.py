"""The runner watches what the vehicles really do, and perimeter-sim behaves like the real ArduCopter here.

Real perimeter-sim processes, real UDP, the real CLI; a second MAVLink connection plays the pilot (or the
failsafe) that disarms or switches a vehicle mid-game.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from perimeter_mav.runner.demo import play_on_links, sim_homes
from perimeter_mav.runner.processes import sim_pair
from perimeter_mav.scenario import from_mapping

pytestmark = pytest.mark.loopback
REPO = Path(__file__).resolve().parents[2]

SMALL = {"game": {"R_m": 3.0, "r0_over_R": 2.0}, "defender": {"takeoff_altitude_m": 2.0}}
SMALL_TOML = """
[game]
R_m = 3.0
r0_over_R = 2.0
[defender]
takeoff_altitude_m = 2.0
"""
AP_GUIDED, AP_RTL = 4, 6
POS_ONLY = 0b110111111000


def _sim_args(role: str, home: str, *extra: str) -> list[str]:
    vehicle = "quad" if role == "defender" else "rover"
    sysid = "1" if role == "defender" else "2"
    return ["--vehicle", vehicle, "--autopilot", "ardupilot", "--sysid", sysid, f"--home={home}", *extra]


def test_old_start_procedure_fails_against_perimeter_sim(start_sim, lockstep_link):
    """Setpoints streamed right after NAV_TAKEOFF, as the runner did: the copter never lifts off, disarms."""
    sp = start_sim("--lockstep", "--vehicle", "quad", "--autopilot", "ardupilot")
    link = lockstep_link(sp.port)
    link.advance(1.5)
    assert link.command(mav.MAV_CMD_DO_SET_MODE, 1, AP_GUIDED)[0].result == 0
    assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == 0
    assert link.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)[0].result == 0
    msgs = []
    for _ in range(12 * 20):  # 12 s of targets at 20 Hz toward a point above
        link.send(
            mav.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, mav.MAV_FRAME_LOCAL_NED, POS_ONLY, 0.0, 0.0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0
            )
        )
        msgs += link.advance(0.05)
    z = [m.z for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    assert max(-v for v in z) < 0.1  # never left the ground
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert "Disarming motors" in texts  # DISARM_DELAY (10 s) landed and armed
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"][-1]
    assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED


def test_no_target_before_liftoff_reaches_the_takeoff_altitude(start_sim, lockstep_link):
    """The same copter with no target until the climb is done: it climbs to the takeoff altitude."""
    sp = start_sim("--lockstep", "--vehicle", "quad", "--autopilot", "ardupilot")
    link = lockstep_link(sp.port)
    link.advance(1.5)
    link.command(mav.MAV_CMD_DO_SET_MODE, 1, AP_GUIDED)
    link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    link.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)
    msgs = link.advance(8.0)
    z = [m.z for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    assert abs(z[-1] + 3.0) < 0.2
    # a second NAV_TAKEOFF once climbing is refused (what a lost ACK's retry gets)
    assert link.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)[0].result == mav.MAV_RESULT_FAILED


def _play_cli(path: Path, d_url: str, a_url: str, out: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "perimeter_mav.cli",
            "play",
            str(path),
            "--defender",
            d_url,
            "--intruder",
            a_url,
            "--json",
            str(out),
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        start_new_session=True,
    )


def _wait_for_line(proc: subprocess.Popen[str], needle: str, timeout_s: float = 120.0) -> list[str]:
    assert proc.stdout is not None
    seen = []
    deadline = time.monotonic() + timeout_s
    for line in proc.stdout:
        seen.append(line)
        if needle in line or time.monotonic() > deadline:
            break
    assert any(needle in line for line in seen), "".join(seen)
    return seen


@pytest.mark.parametrize(
    ("action", "event"),
    [("disarm", "vehicle_disarmed"), ("rtl", "mode_changed")],
)
def test_pilot_disarm_or_rtl_mid_game_ends_it_within_a_second(tmp_path, lockstep_link, action, event):
    path = tmp_path / "small.toml"
    path.write_text(SMALL_TOML)
    s = from_mapping(SMALL)
    d_home, a_home = sim_homes(s)
    with sim_pair(
        _sim_args("defender", d_home, "--lockstep"), _sim_args("intruder", a_home, "--lockstep")
    ) as (
        d,
        a,
    ):
        out = tmp_path / "result.json"
        proc = _play_cli(path, d.url, a.url, out, "--lockstep")
        try:
            _wait_for_line(proc, "game start")
            pilot = lockstep_link(d.port, src_system=254)  # a second ground station on the vehicle
            if action == "disarm":
                ack, _ = pilot.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)  # forced, in the air
            else:
                ack, _ = pilot.command(mav.MAV_CMD_DO_SET_MODE, 1, AP_RTL)
            assert ack.result == 0
            stdout, stderr = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        assert proc.returncode == 1, stdout + stderr
        result = json.loads(out.read_text())
        assert result["terminal_event"] == event
        assert result["winner"] is None
        err = result["error"]
        assert err.startswith("defender:")
        if action == "disarm":
            assert "Disarming motors" in err  # the autopilot's last message
        else:
            assert "RTL" in err
        events = result["events"]
        t_err = next(e["t_s"] for e in events if e["level"] == "error")
        t_start = next(e["t_s"] for e in events if e["text"] == "game start")
        # the vehicle changed at the pilot's command, at most one loop tick after game start was printed;
        # the runner must see it within one second of sim time
        if action == "disarm":
            t_cause = next(e["t_s"] for e in events if e["text"] == "defender says: Disarming motors")
        else:
            t_cause = t_start
        assert t_err - t_cause <= 1.0, (t_cause, t_err)
        texts = [e["text"] for e in events]
        assert "intruder: holding in HOLD" in texts  # the other vehicle held
        assert not any(t.startswith("defender: holding") for t in texts)  # the pilot's vehicle left alone
        assert "vehicle_disarmed" in stderr or "mode_changed" in stderr  # said on stderr


def test_runner_waits_for_a_booting_autopilot_then_plays(tmp_path):
    s = from_mapping(SMALL)
    d_home, a_home = sim_homes(s)
    with sim_pair(
        _sim_args("defender", d_home, "--lockstep", "--ready-after", "12"),
        _sim_args("intruder", a_home, "--lockstep", "--ready-after", "4"),
    ) as (d, a):
        lines: list[str] = []
        result = play_on_links(s, d.url, a.url, lockstep=True, log=lines.append).to_json()
    assert result.get("error") is None, result.get("error")
    assert result["winner"] == "intruder"
    waiting = [ln for ln in lines if "waiting for the autopilot to be ready" in ln]
    assert waiting and any("defender" in ln for ln in waiting)
    armed = next(e["t_s"] for e in result["events"] if e["text"].startswith("defender: armed"))
    assert armed >= 12.0


def test_not_ready_in_time_says_why_in_the_autopilots_words(tmp_path):
    s = from_mapping({**SMALL, "control": {"ready_timeout_s": 40.0}})
    d_home, a_home = sim_homes(s)
    with sim_pair(
        _sim_args("defender", d_home, "--lockstep", "--ready-after", "1000"),
        _sim_args("intruder", a_home, "--lockstep"),
    ) as (d, a):
        result = play_on_links(s, d.url, a.url, lockstep=True, log=lambda _m: None).to_json()
    # the preflight then says what fails (nothing armed); without it (--skip-preflight) the run is "aborted"
    assert result["terminal_event"] == "preflight_failed"
    assert "not ready to arm after 40 s" in result["error"]
    assert "defender" in result["error"] and "PreArm: EKF3 still initialising" in result["error"]
    assert "intruder" not in result["error"].split(":", 1)[1]  # the intruder was ready


def test_gcs_failsafe_option_lands_the_copter_when_the_runner_dies(tmp_path):
    """[control] gcs_failsafe = "land": FS_GCS_ENABLE armed for the game, so a runner killed with -9 leaves a
    copter that lands by itself (without it, ArduPilot hovers in GUIDED forever); restored after a game."""
    from perimeter_mav.link import VehicleLink

    path = tmp_path / "fs.toml"
    path.write_text(SMALL_TOML + '[control]\ngcs_failsafe = "land"\n')
    s = from_mapping(SMALL)
    d_home, a_home = sim_homes(s)
    with sim_pair(
        _sim_args("defender", d_home, "--speedup", "4"), _sim_args("intruder", a_home, "--speedup", "4")
    ) as (d, a):
        out = tmp_path / "r.json"
        proc = _play_cli(path, d.url, a.url, out)
        try:
            seen = _wait_for_line(proc, "game start")
            assert any("FS_GCS_ENABLE=5" in line for line in seen), "".join(seen)
            os.kill(proc.pid, signal.SIGKILL)  # the runner dies mid-game, no hold, no restore
            proc.wait(10)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        link = VehicleLink(d.url, name="observer", source_system=200)  # not SYSID_MYGCS: it feeds no failsafe
        try:
            link.connect(5.0)
            link.wait_until(lambda: link.mode_name == "LAND", 10.0, "mode LAND after the GCS failsafe")
            link.wait_until(lambda: not link.armed, 30.0, "disarm after landing")
            assert any(st.text.startswith("GCS Failsafe") for st in link.statustexts)
        finally:
            link.close()


def test_gcs_failsafe_parameters_are_restored_after_the_game(tmp_path):
    from perimeter_mav.link import VehicleLink

    s = from_mapping({**SMALL, "control": {"gcs_failsafe": "land"}})
    d_home, a_home = sim_homes(s)
    with sim_pair(
        _sim_args("defender", d_home, "--lockstep"), _sim_args("intruder", a_home, "--lockstep")
    ) as (d, a):
        result = play_on_links(s, d.url, a.url, lockstep=True, log=lambda _m: None).to_json()
        assert result.get("error") is None, result.get("error")
        texts = [e["text"] for e in result["events"]]
        assert any("FS_GCS_ENABLE=5" in t for t in texts) and any("FS_ACTION=2" in t for t in texts)
        for sim, names in ((d, ("FS_GCS_ENABLE",)), (a, ("FS_GCS_ENABLE", "FS_ACTION"))):
            link = VehicleLink(sim.url, name=sim.name)
            try:
                link.connect(5.0, pump=lambda lk=link: lk.advance(0.1))
                for name in names:
                    default = 0.0 if name == "FS_GCS_ENABLE" else 2.0
                    assert link.get_param(name) == default
            finally:
                link.close()
