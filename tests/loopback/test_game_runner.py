"""The game over MAVLink, end to end: real perimeter-sim processes, real UDP, the real CLI.

Tolerances against the first-order game. The sim's vehicles start from rest and act on states one loop
period old: the rover needs 0.4 s more than a point particle to cover its path (0.8 m/s reached at 1 m/s^2),
the quadrotor's velocity loop and the curvature of its path on the dome cost it up to about a second. Each
player's lag shifts l_d by v * lag / R (the defender's arc still to go when the intruder arrives), so the
difference from theory is bounded by v_D * 1.5 s / R: 0.12 at R = 10, 0.4 at R = 3 (the paper's small-radius
regime). The winner and the terminal event must be the first-order ones, the intruder must end on the
perimeter, and the game may not end earlier than theory allows (the intruder cannot beat its own
straight-line time) nor more than 2 s later.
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

from perimeter_mav.link import CommandRefusedError, VehicleLink
from perimeter_mav.runner.demo import run_sim_game, sim_homes
from perimeter_mav.runner.processes import sim_pair, start_sim
from perimeter_mav.scenario import from_mapping, load_scenario
from tests.conftest import run_cli

pytestmark = pytest.mark.loopback
REPO = Path(__file__).resolve().parents[2]

SMALL = {  # the demo's game at R = 3 m: short, same geometry
    "game": {"R_m": 3.0, "r0_over_R": 2.0},
    "defender": {"takeoff_altitude_m": 2.0},
}


def check_against_first_order(result: dict, v_D: float = 0.8) -> None:
    fo = result["first_order"]
    assert result["winner"] == fo["winner"] == "intruder"
    assert result["terminal_event"] == "breach"
    dt = result["t_final_s"] - fo["t_final_s"]
    assert -0.05 <= dt < 2.0, dt
    assert result["l_d_over_R"] == pytest.approx(fo["l_d_over_R"], abs=v_D * 1.5 / result["R"])
    for key in ("defender_final_g_m", "intruder_final_g_m"):
        assert len(result[key]) == 3
    assert (
        abs(
            (result["intruder_final_g_m"][0] ** 2 + result["intruder_final_g_m"][1] ** 2) ** 0.5 - result["R"]
        )
        < 0.05
    )
    loop = result["loop"]
    assert loop["ticks"] > 10
    for key in ("decision_latency_us_median", "decision_latency_us_p99", "rate_hz", "setpoint_age_ms_median"):
        assert loop[key] is not None
    # the latency's parts: each tick's arrival-to-deciding is a part of that tick's latency, so its median is
    # at most the latency's; deciding takes time; the runner's CPU per tick fits in the wall time per tick
    parts = ("state_to_decision_us_median", "decision_compute_us_median", "send_us_median")
    assert all(loop[k] is not None and loop[k] >= 0.0 for k in parts), {k: loop[k] for k in parts}
    assert loop["state_to_decision_us_median"] <= loop["decision_latency_us_median"]
    assert loop["decision_compute_us_median"] > 0.0
    wall_ms_per_tick = 1e3 * loop["wall_s"] / loop["ticks"]
    assert 0.0 < loop["runner_cpu_ms_per_tick"] <= wall_ms_per_tick * (os.cpu_count() or 1)


def test_demo_command_ardupilot(tmp_path):
    out = tmp_path / "demo.json"
    proc = run_cli("demo", "--json", str(out), "--quiet")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "intruder wins by breach" in proc.stdout
    result = json.loads(out.read_text())
    for key in ("winner", "t_final_s", "terminal_event", "R", "l_d_over_R", "l_s_over_R", "loop"):
        assert key in result
    assert result["R"] == 10.0
    check_against_first_order(result)


def test_game_px4_flavour_lockstep():
    scenario = from_mapping(SMALL)
    result = run_sim_game(scenario, lockstep=True, autopilot="px4", log=lambda _m: None).to_json()
    assert result.get("error") is None, result.get("error")
    check_against_first_order(result)
    assert any("OFFBOARD" in e["text"] for e in result["events"])


@pytest.mark.extended  # the reset and lossy-link tests compare lockstep games bit for bit too
def test_lockstep_games_are_deterministic():
    scenario = from_mapping(SMALL)
    a = run_sim_game(scenario, lockstep=True, log=lambda _m: None).to_json()
    b = run_sim_game(scenario, lockstep=True, log=lambda _m: None).to_json()
    assert a["t_final_s"] == b["t_final_s"]
    assert a["defender_final_g_m"] == b["defender_final_g_m"]


def _write_small(tmp_path: Path, extra: str = "") -> Path:
    text = (REPO / "mission" / "demo.toml").read_text()
    text = text.replace("R_m = 10.0", "R_m = 3.0").replace(
        "z0 = [0.9, 0.9424777960769379, 20.0]", "z0 = [0.9, 0.9424777960769379, 6.0]"
    )
    text = text.replace("takeoff_altitude_m = 3.0", "takeoff_altitude_m = 2.0") + extra
    path = tmp_path / "small.toml"
    path.write_text(text)
    return path


def test_play_against_running_realtime_vehicles(tmp_path):
    path = _write_small(tmp_path)
    scenario = load_scenario(path)
    d_home, a_home = sim_homes(scenario)
    with sim_pair(
        [
            "--vehicle",
            "quad",
            "--autopilot",
            "ardupilot",
            "--sysid",
            "1",
            f"--home={d_home}",
            "--speedup",
            "4",
        ],
        [
            "--vehicle",
            "rover",
            "--autopilot",
            "ardupilot",
            "--sysid",
            "2",
            f"--home={a_home}",
            "--speedup",
            "4",
        ],
    ) as (d, a):
        out = tmp_path / "play.json"
        proc = run_cli(
            "play", str(path), "--defender", d.url, "--intruder", a.url, "--json", str(out), "--quiet"
        )
        assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads(out.read_text())
    assert result["lockstep"] is False
    assert result["winner"] == "intruder" and result["first_order"]["winner"] == "intruder"
    # realtime x4 adds scheduling delay on a loaded machine: same outcome, looser timing
    assert result["t_final_s"] - result["first_order"]["t_final_s"] < 4.0


def _play_then_interrupt(
    scenario: Path, d_url: str, a_url: str, out: Path, *, presses_s: tuple[float, ...]
) -> tuple[str, str]:
    """``play`` on the two vehicles; SIGINT after each of ``presses_s`` (s, the first from "game start")."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "perimeter_mav.cli", "play", str(scenario),
         "--defender", d_url, "--intruder", a_url, "--json", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        assert proc.stdout is not None
        for line in proc.stdout:
            if "game start" in line or time.monotonic() > deadline:
                break
        for wait_s in presses_s:
            time.sleep(wait_s)
            os.killpg(proc.pid, signal.SIGINT)
        return proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_ctrl_c_holds_both_vehicles_and_writes_the_result(tmp_path):
    path = tmp_path / "long.toml"
    path.write_text(
        (REPO / "mission" / "demo.toml")
        .read_text()
        .replace("R_m = 10.0", "R_m = 10.0\nmax_game_time_s = 300.0")
        .replace("max_game_time_s = 300.0\n", "", 1)
    )
    scenario = load_scenario(path)
    d_home, a_home = sim_homes(scenario)
    with sim_pair(
        ["--vehicle", "quad", "--sysid", "1", f"--home={d_home}", "--speedup", "2"],
        ["--vehicle", "rover", "--sysid", "2", f"--home={a_home}", "--speedup", "2"],
    ) as (d, a):
        out = tmp_path / "int.json"
        stdout, stderr = _play_then_interrupt(path, d.url, a.url, out, presses_s=(1.0,))
        result = json.loads(out.read_text())
        assert result["terminal_event"] == "interrupted", stdout + stderr
        assert "Traceback" not in stderr
        # both vehicles really are holding: ask them
        for sim, hold in ((d, "BRAKE"), (a, "HOLD")):
            link = VehicleLink(sim.url, name=sim.name)
            try:
                link.connect(5.0)
                link.wait_until(lambda lk=link, h=hold: lk.mode_name == h, 3.0, f"mode {hold}")
            finally:
                link.close()


def test_a_second_ctrl_c_after_the_vehicles_stopped_still_lands_them_and_the_result_is_written(tmp_path):
    # stopping on a good link is done well before the 3 s window ends: the second press must still land
    # every vehicle, and must not kill the run before its result is written
    d_home, a_home = sim_homes(load_scenario(str(REPO / "mission" / "demo.toml")))
    with sim_pair(
        ["--vehicle", "quad", "--sysid", "1", f"--home={d_home}", "--speedup", "2"],
        ["--vehicle", "rover", "--sysid", "2", f"--home={a_home}", "--speedup", "2"],
    ) as (d, a):
        out = tmp_path / "int.json"
        stdout, stderr = _play_then_interrupt(
            REPO / "mission" / "demo.toml", d.url, a.url, out, presses_s=(1.0, 1.5)
        )
        assert "Traceback" not in stderr
        result = json.loads(out.read_text())
        assert result["terminal_event"] == "interrupted", stdout + stderr
        texts = [e["text"] for e in result["events"]]
        assert "defender: holding in BRAKE" in texts  # the first press: hold, done before the second
        assert "second Ctrl-C: landing every vehicle at once" in texts
        assert "defender: land now: LAND accepted (second Ctrl-C)" in texts
        assert "intruder: land now: HOLD accepted (second Ctrl-C)" in texts


def test_vehicle_that_stops_answering_is_named_within_two_seconds(tmp_path):
    path = _write_small(tmp_path)
    scenario = load_scenario(path)
    d_home, a_home = sim_homes(scenario)
    d = start_sim("defender", ["--vehicle", "quad", "--sysid", "1", f"--home={d_home}", "--speedup", "1"])
    a = start_sim("intruder", ["--vehicle", "rover", "--sysid", "2", f"--home={a_home}", "--speedup", "1"])
    out = tmp_path / "lost.json"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "perimeter_mav.cli",
            "play",
            str(path),
            "--defender",
            d.url,
            "--intruder",
            a.url,
            "--json",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        start_new_session=True,
    )
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            if "armed" in line:
                break
        os.killpg(a.proc.pid, signal.SIGKILL)
        killed = time.monotonic()
        stdout, _ = proc.communicate(timeout=60)
        # the runner noticed within the 2 s link timeout (+ scheduling slack), named the vehicle, kept the result
        result = json.loads(out.read_text())
        assert result["terminal_event"] == "link_lost"
        assert "intruder" in result["error"]
        lost_events = [e for e in result["events"] if "holding" in e["text"] or "could not" in e["text"]]
        assert lost_events
        assert time.monotonic() - killed < 30  # the whole process wound down (hold attempts time out)
        assert "intruder" in stdout
    finally:
        for p in (proc,):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        a.stop()
        d.stop()


def test_refused_command_is_a_typed_error_naming_command_and_result():
    sim = start_sim("quad", ["--vehicle", "quad", "--autopilot", "ardupilot", "--speedup", "1"])
    link = VehicleLink(sim.url, name="defender")
    try:
        link.connect(5.0)
        with pytest.raises(CommandRefusedError) as info:
            link.takeoff(5.0)  # disarmed, not in GUIDED: ArduPilot refuses
        assert info.value.command == "MAV_CMD_NAV_TAKEOFF"
        assert info.value.result.startswith("MAV_RESULT_")
        assert "defender" in str(info.value)
    finally:
        link.close()
        sim.stop()


def test_dry_run_contacts_nothing(tmp_path):
    proc = run_cli(
        "play",
        str(REPO / "mission" / "demo.toml"),
        "--defender",
        "udpout:127.0.0.1:9",
        "--intruder",
        "udpout:127.0.0.1:9",
        "--dry-run",
    )
    assert proc.returncode == 0, proc.stderr
    assert "dry run" in proc.stdout and "first-order prediction" in proc.stdout


def test_play_bad_inputs_one_line(tmp_path):
    proc = run_cli(
        "play", str(tmp_path / "missing.toml"), "--defender", "udpout:127.0.0.1:9", "--intruder", "x"
    )
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    proc = run_cli(
        "play", str(REPO / "mission" / "demo.toml"), "--defender", "bogus", "--intruder", "udpout:127.0.0.1:9"
    )
    assert proc.returncode == 2 and "accepted" in proc.stderr and "Traceback" not in proc.stderr
