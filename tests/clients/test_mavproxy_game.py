"""MAVProxy as a ground station while the runner plays a game: real processes, real UDP, the real CLI.

Three things are checked with MAVProxy itself: a ground station on the vehicles' own ports does not slow
the runner (rates per link), a ground station behind ``play --gcs`` sees both vehicles and can take one
over, and the .tlog MAVProxy wrote while the runner flew replays as the live game
(``perimeter-mav replay``).

Stream rates are per link (docs/sim-mavlink.md, "Ports and peers"): MAVProxy on a vehicle's ``--out`` port
asks for its own rates (REQUEST_DATA_STREAM ALL at its ``streamrate``) and gets them on its link, while the
runner's link keeps the rates the runner asked for. The test makes MAVProxy ask again in the middle of the
game (``set streamrate 5``: MAVProxy re-sends its requests when the setting changes), which is the moment a
vehicle that keeps rates per vehicle would slow the runner's positions to 5 Hz.

The runner's loop ticks on its own clock, so what such a vehicle costs the game is the freshness of the
states it decides on, and the test asserts both: the loop's rate and tick count, and the median state age.
With perimeter-sim's schedules made global again (one schedule for every peer) the loop still ticks at
20 Hz but the median age rises from about 20 ms to about 120 ms and the test fails.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from perimeter_mav.runner.demo import sim_homes
from perimeter_mav.runner.processes import sim_pair
from perimeter_mav.scenario import load_scenario
from tests.clients.mavproxy_proc import MAVPROXY, MavProxy
from tests.conftest import free_udp_port

pytestmark = [
    pytest.mark.clients,
    pytest.mark.loopback,
    pytest.mark.skipif(MAVPROXY is None, reason="mavproxy not installed"),
]
REPO = Path(__file__).resolve().parents[2]
SPEEDUP = 2.0
RATE_HZ = 20.0  # the scenario's loop rate


def small_scenario(tmp_path: Path) -> Path:
    """The demo's game at R = 3 m (about 5 s of game)."""
    text = (REPO / "mission" / "demo.toml").read_text()
    text = text.replace("R_m = 10.0", "R_m = 3.0").replace(
        "z0 = [0.9, 0.9424777960769379, 20.0]", "z0 = [0.9, 0.9424777960769379, 6.0]"
    )
    path = tmp_path / "small.toml"
    path.write_text(text.replace("takeoff_altitude_m = 3.0", "takeoff_altitude_m = 2.0"))
    return path


def sim_args(role: str, home: str, *extra: str) -> list[str]:
    vehicle, sysid = ("quad", "1") if role == "defender" else ("rover", "2")
    return ["--vehicle", vehicle, "--autopilot", "ardupilot", "--sysid", sysid, f"--home={home}", *extra]


def start_play(scenario: Path, d_url: str, a_url: str, out: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            *(sys.executable, "-m", "perimeter_mav.cli", "play", str(scenario)),
            *("--defender", d_url, "--intruder", a_url, "--json", str(out), *extra),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        start_new_session=True,
    )


def wait_line(proc: subprocess.Popen[str], needle: str, timeout_s: float = 120.0) -> str:
    assert proc.stdout is not None
    seen = []
    deadline = time.monotonic() + timeout_s
    for line in proc.stdout:
        seen.append(line)
        if needle in line:
            return "".join(seen)
        if time.monotonic() > deadline:
            break
    raise AssertionError(f"play never printed {needle!r}:\n{''.join(seen)}")


def finish(proc: subprocess.Popen[str], timeout_s: float = 90.0) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def positions_in(tlog: Path, sysid: int) -> list[int]:
    """time_boot_ms of every LOCAL_POSITION_NED of ``sysid`` in a .tlog (pymavlink's reader)."""
    log = mavutil.mavlink_connection(str(tlog))
    out = []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        if m.get_srcSystem() == sysid:
            out.append(int(m.time_boot_ms))
    return out


@pytest.fixture(scope="module")
def attached_game(tmp_path_factory) -> dict:
    """One realtime game (x2) with MAVProxy on both vehicles' ``--out`` ports (two masters, one .tlog).

    MAVProxy asks for 5 Hz of everything on both links right after the game starts; the runner writes its
    own .tlog. Returns the paths and the live result.
    """
    tmp = tmp_path_factory.mktemp("attached")
    scenario = small_scenario(tmp)
    d_home, a_home = sim_homes(load_scenario(scenario))
    ports = {"defender": free_udp_port(), "intruder": free_udp_port()}
    clock = ("--speedup", f"{SPEEDUP:g}")
    paths = {
        "scenario": scenario,
        "gcs": tmp / "gcs.tlog",
        "runner": tmp / "runner.tlog",
        "out": tmp / "r.json",
    }
    with sim_pair(
        sim_args("defender", d_home, *clock, "--out", f"127.0.0.1:{ports['defender']}"),
        sim_args("intruder", a_home, *clock, "--out", f"127.0.0.1:{ports['intruder']}"),
    ) as (d, a):
        mp = MavProxy(
            f"udpin:127.0.0.1:{ports['defender']}",
            tmp,
            f"--master=udpin:127.0.0.1:{ports['intruder']}",
            logfile=paths["gcs"],
        )
        try:
            mp.wait_for("Detected vehicle 1:1", 30)
            mp.wait_for("Detected vehicle 2:1", 30)
            proc = start_play(scenario, d.url, a.url, paths["out"], "--tlog", str(paths["runner"]))
            try:
                wait_line(proc, "game start")
                mp.send("set streamrate 5")  # MAVProxy asks for 5 Hz of every stream on its first link...
                mp.send("set streamrate2 5")  # ... and on its second, now
                stdout, stderr = finish(proc)
            finally:
                if proc.poll() is None:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
        finally:
            mp.stop()
    assert proc.returncode == 0, stdout + stderr
    return {**paths, "result": json.loads(paths["out"].read_text())}


def test_mavproxy_on_both_out_ports_does_not_slow_the_runner(attached_game):
    result = attached_game["result"]
    assert result["winner"] == "intruder" and result["terminal_event"] == "breach"
    loop = result["loop"]
    # the loop ran at its rate for the whole game (the vehicles' clock runs SPEEDUP times the wall clock)
    assert loop["ticks"] == pytest.approx(result["t_final_s"] * RATE_HZ, abs=3)
    assert loop["rate_hz"] / SPEEDUP == pytest.approx(RATE_HZ, rel=0.1)
    # and it decided on fresh states: the runner's 50 Hz positions, not MAVProxy's 5 Hz (whose median age
    # would be 100 ms and more); the margin covers a loaded machine at x2
    assert loop["setpoint_age_ms_median"] < 60.0, loop
    # MAVProxy got what it asked for on its own links: 5 Hz from game start (its tlog, pymavlink's reader),
    # while the runner's links carried what the runner asked for over the same stretch (the runner's
    # --tlog): 50 Hz from the copter, 25 Hz from the rover (ArduPilot Rover's cap, docs/runner.md)
    for role, sysid, ours_ms in (("defender", 1, 20), ("intruder", 2, 40)):
        stamps = positions_in(attached_game["gcs"], sysid)
        gaps = [b - a for a, b in itertools.pairwise(stamps)]
        assert statistics.median(gaps[-10:]) == pytest.approx(200, abs=10), (role, gaps[-20:])
        switched = next(i for i in range(len(gaps) - 4) if all(g == 200 for g in gaps[i : i + 4]))
        t_from = stamps[switched]
        ours = [t for t in positions_in(attached_game["runner"], sysid) if t_from <= t <= t_from + 2000]
        ours_gaps = [b - a for a, b in itertools.pairwise(ours)]
        assert statistics.median(ours_gaps) == ours_ms, (role, ours_gaps)
        assert len(ours_gaps) >= 2000 // ours_ms - 2, (role, len(ours_gaps))


def replay_cli(tlog: Path, scenario: Path, out: Path) -> dict:
    proc = subprocess.run(
        [
            *(sys.executable, "-m", "perimeter_mav.cli", "replay", str(tlog), "--scenario", str(scenario)),
            *("--json", str(out), "--quiet"),
        ],
        capture_output=True,
        text=True,
        timeout=240,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return json.loads(out.read_text())


def check_replay_against_live(r: dict, live: dict, *, start_found: bool) -> None:
    """The tolerance of docs/logs-and-gcs.md ("How close a replay is"), from the run's own measurements.

    The runner paired the newest states it had, up to ``state_skew_ms_max`` apart; the replay pairs them at
    equal vehicle time, up to its clock offset's uncertainty ``u`` off: the players' positions differ by
    at most (v_D + v_A) (skew + u), so l_d / R by that over R, plus 5 mm / R of interpolation between samples
    (the chord of 0.2 m of arc on R = 3 m is 1.7 mm). The final instant: the runner stamps a state with its
    loop's time, which runs ahead of the state by its age (at most ``setpoint_age_ms_max``); a start found
    from the motion is good to one loop period (the runner's first command goes out one period into the
    game) and the width of the log's sample interval the onset was placed in (``start_uncertainty_ms``:
    MAVProxy logs at its 4 Hz default, 250 ms, until it asks for 5 Hz).
    """
    s = live["scenario"]
    v = s["defender_speed_mps"] + s["intruder_speed_mps"]
    skew = live["loop"]["state_skew_ms_max"] / 1000.0
    age = live["loop"]["setpoint_age_ms_max"] / 1000.0
    u = r["replay"]["clock_offset_uncertainty_ms"] / 1000.0
    assert r["winner"] == live["winner"] and r["terminal_event"] == live["terminal_event"]
    assert abs(r["l_d_over_R"] - live["l_d_over_R"]) <= v * (skew + u) / live["R"] + 0.005 / live["R"]
    dt = (1.0 / s["loop_rate_hz"] + r["replay"]["start_uncertainty_ms"] / 1000.0) if start_found else 0.0
    assert abs(r["t_final_s"] - live["t_final_s"]) <= age + u + dt + 0.01
    assert r["first_order"] == live["first_order"]


def test_replay_of_mavproxys_own_tlog_is_the_live_game(attached_game, tmp_path):
    """A .tlog MAVProxy wrote (``--logfile``) while the runner flew the vehicles: another observer's log."""
    live = attached_game["result"]
    r = replay_cli(attached_game["gcs"], attached_game["scenario"], tmp_path / "replay.json")
    assert (r["replay"]["defender_sysid"], r["replay"]["intruder_sysid"]) == (1, 2)
    assert r["replay"]["start_from"].startswith("motion from the start points")  # no runner frames in it
    assert r["replay"]["clock_offset_from"].startswith("arrival times")
    check_replay_against_live(r, live, start_found=True)


def test_replay_of_the_runners_realtime_tlog_is_the_live_game(attached_game, tmp_path):
    live = attached_game["result"]
    r = replay_cli(attached_game["runner"], attached_game["scenario"], tmp_path / "replay.json")
    assert r["replay"]["start_from"].startswith("the runner's first game setpoint")
    check_replay_against_live(r, live, start_found=False)
    # two observers of one flight agree with each other: only the clocks' uncertainties part them
    other = replay_cli(attached_game["gcs"], attached_game["scenario"], tmp_path / "other.json")
    s = live["scenario"]
    v = s["defender_speed_mps"] + s["intruder_speed_mps"]
    u = (r["replay"]["clock_offset_uncertainty_ms"] + other["replay"]["clock_offset_uncertainty_ms"]) / 1000
    assert abs(r["l_d_over_R"] - other["l_d_over_R"]) <= v * u / live["R"] + 0.005 / live["R"]


@pytest.mark.extended  # the router's routing is in tests/loopback/test_router.py over raw sockets
def test_mavproxy_behind_gcs_sees_both_vehicles_and_takes_one_over(tmp_path):
    """``play --gcs``: MAVProxy listening on a ground-station port shows both systems; a person's ``mode
    LOITER`` for system 1 reaches the defender only, and the runner ends the game with ``mode_changed``."""
    scenario = small_scenario(tmp_path)
    d_home, a_home = sim_homes(load_scenario(scenario))
    gcs_port = free_udp_port()
    clock = ("--speedup", f"{SPEEDUP:g}")
    with sim_pair(sim_args("defender", d_home, *clock), sim_args("intruder", a_home, *clock)) as (d, a):
        mp = MavProxy(f"udpin:127.0.0.1:{gcs_port}", tmp_path, logfile=tmp_path / "gcs.tlog")
        try:
            out = tmp_path / "result.json"
            proc = start_play(
                scenario,
                d.url,
                a.url,
                out,
                "--gcs",
                f"udpout:127.0.0.1:{gcs_port}",
                "--tlog",
                str(tmp_path / "r.tlog"),
            )
            try:
                mp.wait_for("Detected vehicle 1:1", 60)
                mp.wait_for("Detected vehicle 2:1", 30)
                wait_line(proc, "game start")
                mp.send("set streamrate 5")  # it asks both vehicles for 5 Hz of everything, now
                mp.send("vehicle 1")
                mp.wait_for("Set vehicle 1", 10)
                mp.send("mode LOITER")
                stdout, stderr = finish(proc)
            finally:
                if proc.poll() is None:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
        finally:
            mp.stop()
    assert proc.returncode == 1, stdout + stderr
    result = json.loads(out.read_text())
    assert result["terminal_event"] == "mode_changed" and result["winner"] is None
    assert result["error"].startswith("defender: mode changed to LOITER without the runner asking")
    texts = [e["text"] for e in result["events"]]
    assert "intruder: holding in HOLD" in texts  # the other vehicle held
    assert not any(t.startswith("defender: holding") for t in texts)  # the person's vehicle left alone
    gcs = result["gcs"]
    assert gcs["to_gcs"] > 100 and gcs["routed"].get("1", 0) > 0
    assert "255:230" in gcs["gcs_systems"]  # MAVProxy's own identity
    # its heartbeats and its stream-rate requests stayed off the game's links
    assert gcs["dropped"].get("gcs_heartbeat", 0) > 0 and gcs["dropped"].get("stream_rate_request", 0) > 0
    # MAVProxy saw both systems' telemetry (its own tlog)
    log = mavutil.mavlink_connection(str(tmp_path / "gcs.tlog"))
    seen = set()
    while (m := log.recv_match(type="HEARTBEAT")) is not None:
        seen.add((m.get_srcSystem(), m.type))
    assert {(1, 2), (2, 10)} <= seen  # the quadrotor and the ground rover
    # its request did not slow the game's link: the runner kept its 50 Hz positions to the end
    stamps = positions_in(tmp_path / "r.tlog", 1)
    assert statistics.median([b - a for a, b in itertools.pairwise(stamps[-40:])]) == 20
    # and what it sent the defender is in the runner's tlog, as sent on the defender's link
    sent = mavutil.mavlink_connection(str(tmp_path / "r.tlog"))
    modes = []
    while (m := sent.recv_match(type="COMMAND_LONG")) is not None:
        if m.get_srcComponent() == 230 and m.command == 176:
            modes.append((m.target_system, m.param2, m._link))
    assert modes and all(mode == (1, 5.0, 3) for mode in modes), modes
