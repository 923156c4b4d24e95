"""Games over bad links: a fault-injecting proxy (python -m perimeter_mav.link.faultproxy) between the runner and each vehicle.

Lockstep must be exactly once: with loss, duplication, reordering and corruption the result is the same
bit for bit as without. Realtime must ride out 20 % loss. Lost ACKs are judged by the vehicle's state. The
healthy vehicle is held first when the other's link dies. Errors that used to read "no heartbeat" after a
long wait name their cause within a few seconds, on stderr.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from perimeter_mav.runner.demo import play_on_links, sim_homes
from perimeter_mav.runner.processes import sim_pair, start_sim
from perimeter_mav.scenario import from_mapping

pytestmark = pytest.mark.loopback
REPO = Path(__file__).resolve().parents[2]

SMALL = {"game": {"R_m": 3.0, "r0_over_R": 2.0}, "defender": {"takeoff_altitude_m": 2.0}}
OUTCOME = ("winner", "terminal_event", "t_final_s", "l_d_over_R", "defender_final_g_m", "intruder_final_g_m")


def _args(role: str, home: str, *extra: str) -> list[str]:
    vehicle, sysid = ("quad", "1") if role == "defender" else ("rover", "2")
    return ["--vehicle", vehicle, "--autopilot", "ardupilot", "--sysid", sysid, f"--home={home}", *extra]


def _game(
    fault_proxy,
    faults_d: tuple[str, ...],
    faults_a: tuple[str, ...],
    *,
    lockstep: bool,
    speedup: float = 1.0,
    scenario: dict | None = None,
):
    s = from_mapping(SMALL if scenario is None else scenario)
    d_home, a_home = sim_homes(s)
    clock = ("--lockstep",) if lockstep else ("--speedup", f"{speedup:g}")
    with sim_pair(_args("defender", d_home, *clock), _args("intruder", a_home, *clock)) as (d, a):
        d_url, a_url = d.url, a.url
        proxies = []
        if faults_d:
            proxies.append(fault_proxy(d.port, *faults_d))
            d_url = proxies[-1].url
        if faults_a:
            proxies.append(fault_proxy(a.port, *faults_a))
            a_url = proxies[-1].url
        result = play_on_links(s, d_url, a_url, lockstep=lockstep, log=lambda _m: None).to_json()
        counters = [p.stop() for p in proxies]
    return result, counters


def test_lockstep_over_a_lossy_link_gives_the_same_result_bit_for_bit(fault_proxy):
    clean, _ = _game(fault_proxy, (), (), lockstep=True)
    assert clean.get("error") is None, clean.get("error")
    assert clean["loop"]["lockstep_repeats"] == 0  # a clean link needs no repeat (the connect used to)
    faults = ("--loss", "0.05", "--dup", "0.02", "--reorder", "0.02", "--corrupt", "0.01")
    lossy, counters = _game(fault_proxy, (*faults, "--seed", "3"), (*faults, "--seed", "4"), lockstep=True)
    assert lossy.get("error") is None, lossy.get("error")
    for key in OUTCOME:
        assert lossy[key] == clean[key], key
    # the faults did happen, both ways (a tick is one datagram each way per vehicle: ~300 per link here)
    assert sum(c["down"]["dropped"] for c in counters) > 10, counters
    assert sum(c["up"]["dropped"] for c in counters) > 10, counters
    assert lossy["loop"]["lockstep_repeats"] > 10


def test_a_signed_lockstep_game_over_a_lossy_link_is_the_unsigned_game_bit_for_bit(fault_proxy):
    # Signed links: the runner's setpoints and advances are pymavlink's own frames (the fast frame encoder
    # of the lockstep tick is for unsigned frames only), and a vehicle's replay of an interval carries
    # fresh signatures -- MAVLink's replay protection drops a signed frame whose timestamp it has seen, so
    # replayed frames as they were never arrived and the first lost datagram ended the game.
    clean, _ = _game(fault_proxy, (), (), lockstep=True)
    assert clean.get("error") is None, clean.get("error")
    s = from_mapping(SMALL)
    d_home, a_home = sim_homes(s)
    key = "right-key"
    signed = ("--lockstep", "--signing-key", key)
    with sim_pair(_args("defender", d_home, *signed), _args("intruder", a_home, *signed)) as (d, a):
        faults = ("--loss", "0.05", "--dup", "0.02", "--reorder", "0.02")
        proxies = [fault_proxy(d.port, *faults, "--seed", "3"), fault_proxy(a.port, *faults, "--seed", "4")]
        lossy = play_on_links(
            s, proxies[0].url, proxies[1].url, lockstep=True, signing_key=key, log=lambda _m: None
        ).to_json()
        counters = [p.stop() for p in proxies]
    assert lossy.get("error") is None, lossy.get("error")
    for name in OUTCOME:
        assert lossy[name] == clean[name], name
    assert sum(c["down"]["dropped"] for c in counters) > 10, counters  # the faults did happen
    assert lossy["loop"]["lockstep_repeats"] > 10


@pytest.mark.extended
def test_lockstep_losses_on_the_start_commands_are_not_a_lost_link(fault_proxy):
    # seeds of `bench faults lockstep` whose losses fall on the intruder's start commands: its link retries
    # in wall time while neither vehicle is asked to advance, so the defender says nothing for 2 s -- the
    # runner's own wait, which was taken for a lost defender link ("vehicle silent for 2.1 s")
    clean, _ = _game(fault_proxy, (), (), lockstep=True)
    bench = ("--loss", "0.05", "--dup", "0.02", "--reorder", "0.02")
    again, _ = _game(fault_proxy, (*bench, "--seed", "6"), (*bench, "--seed", "7"), lockstep=True)
    assert again.get("error") is None, again.get("error")
    for key in OUTCOME:
        assert again[key] == clean[key], key


def test_lockstep_lost_advance_acks_at_connect_and_mid_game(fault_proxy):
    clean, _ = _game(fault_proxy, (), (), lockstep=True)
    drops = ("--drop", "down:COMMAND_ACK:command=31010:2", "--drop", "down:COMMAND_ACK:command=31010:1@150")
    lossy, counters = _game(
        fault_proxy, drops, ("--drop", "up:COMMAND_LONG:command=31010:1@120"), lockstep=True
    )
    assert lossy.get("error") is None, lossy.get("error")
    assert counters[0]["down"]["targeted"] == 3 and counters[1]["up"]["targeted"] == 1
    for key in OUTCOME:
        assert lossy[key] == clean[key], key


def test_realtime_game_rides_out_20_percent_loss_both_ways(fault_proxy):
    # The demo's R = 10 m game: at R = 3 m the sim's margin is 0.36 m of arc, and the delays the losses add
    # tip it to a capture in about one game in four (`perimeter-mav bench faults realtime`: 5 of 20; a
    # fresh-clone CI run hit one), which says nothing about riding out the loss.
    loss = ("--loss", "0.2", "--seed", "11")
    result, counters = _game(fault_proxy, loss, loss, lockstep=False, speedup=2.0, scenario={})
    assert result.get("error") is None, result.get("error")
    assert result["winner"] == "intruder" == result["first_order"]["winner"]
    assert result["l_d_over_R"] == pytest.approx(result["first_order"]["l_d_over_R"], abs=0.15)
    assert counters[0]["down"]["dropped"] > 50 and counters[0]["up"]["dropped"] > 50


def test_lost_takeoff_ack_is_judged_by_the_climb(fault_proxy):
    # realtime: the retry of NAV_TAKEOFF reaches a copter already climbing, which refuses it (as ArduCopter)
    result, counters = _game(
        fault_proxy, ("--drop", "down:COMMAND_ACK:command=22:1"), (), lockstep=False, speedup=2.0
    )
    assert counters[0]["down"]["targeted"] == 1
    assert result.get("error") is None, result.get("error")
    assert result["winner"] == "intruder"
    assert any("ACK was lost" in e["text"] and e["level"] == "warning" for e in result["events"])


def test_dead_defender_link_holds_the_intruder_first(fault_proxy):
    # the defender's link goes dark after the 20th velocity-only target (1 s into the game): link lost,
    # named; the healthy intruder is put into hold before any attempt on the defender
    s = from_mapping(SMALL)
    d_home, a_home = sim_homes(s)
    with sim_pair(_args("defender", d_home), _args("intruder", a_home)) as (d, a):  # x1: 4 s of game left
        velocity_only = 0b110111000111  # the game's targets (position, acceleration, yaw ignored)
        proxy = fault_proxy(
            d.port, "--blackout-on", f"up:SET_POSITION_TARGET_LOCAL_NED:type_mask={velocity_only}:20:1000"
        )
        t0 = time.monotonic()
        result = play_on_links(s, proxy.url, a.url, lockstep=False, log=lambda _m: None).to_json()
        wall = time.monotonic() - t0
        counters = proxy.stop()
    assert result["terminal_event"] == "link_lost", (result.get("error"), counters)
    assert result["error"].startswith("defender")
    texts = [e["text"] for e in result["events"]]
    held = texts.index("intruder: holding in HOLD")
    tried = [i for i, t in enumerate(texts) if t.startswith("defender: could not switch to hold")]
    assert tried and held < tried[0]
    assert wall < 60


def _cli(*args: str, timeout: float = 60) -> tuple[subprocess.CompletedProcess[str], float]:
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "perimeter_mav.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
    )
    return proc, time.monotonic() - t0


def test_udp_port_without_listener_is_named_within_seconds(udp_port):
    proc, wall = _cli(
        "play",
        str(REPO / "mission" / "demo.toml"),
        "--defender",
        f"udpout:127.0.0.1:{udp_port}",
        "--intruder",
        f"udpout:127.0.0.1:{udp_port}",
        "--quiet",
    )
    assert proc.returncode == 1
    assert "nothing listens" in proc.stderr and f"127.0.0.1:{udp_port}" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert wall < 8.0


@pytest.mark.parametrize(("key", "words"), [("wrong-key", "different key"), (None, "--signing-key")])
def test_signing_mismatch_is_named_within_seconds(key, words):
    s = from_mapping(SMALL)
    d_home, a_home = sim_homes(s)
    with sim_pair(
        _args("defender", d_home, "--signing-key", "right-key"),
        _args("intruder", a_home, "--signing-key", "right-key"),
    ) as (d, a):
        extra = ("--signing-key", key) if key else ()
        proc, wall = _cli(
            "play",
            str(REPO / "mission" / "demo.toml"),
            "--defender",
            d.url,
            "--intruder",
            a.url,
            "--quiet",
            *extra,
        )
    assert proc.returncode == 1
    assert "defender" in proc.stderr and "sign" in proc.stderr and words in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    assert wall < 12.0


def test_kill_9_of_the_demo_leaves_no_vehicle_behind():
    proc = subprocess.Popen(
        [sys.executable, "-m", "perimeter_mav.cli", "demo", "--speedup", "1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        start_new_session=True,
    )
    assert proc.stdout is not None
    pids: list[int] = []
    try:
        for line in proc.stdout:
            if line.startswith("vehicles up:"):
                break
        pids = _children_running_sim(proc.pid)
        assert len(pids) == 2, pids
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 10
        alive = pids
        while alive and time.monotonic() < deadline:
            time.sleep(0.1)
            alive = [p for p in pids if _alive(p)]
        assert not alive, f"vehicles still running after kill -9 of the demo: {alive}"
    finally:
        for p in pids:
            if _alive(p):
                os.killpg(p, signal.SIGKILL)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _children_running_sim(parent: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().split(")")[-1].split()[1])
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                argv = f.read().split(b"\0")
        except OSError:
            continue
        if ppid == parent and b"sim" in argv and b"-m" in argv:
            out.append(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie has exited; it only waits for its parent (init here) to collect it
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def test_hand_started_vehicle_keeps_running_without_its_starter():
    # a perimeter-sim started by hand (no --exit-on-eof) outlives a closed stdin, as before
    sim = subprocess.Popen(
        [sys.executable, "-m", "sim", "--port", "0"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        start_new_session=True,
    )
    try:
        assert sim.stdout is not None and "ready" in sim.stdout.readline()
        sim.stdin.close()  # type: ignore[union-attr]
        time.sleep(1.0)
        assert sim.poll() is None
    finally:
        os.killpg(sim.pid, signal.SIGKILL)
        sim.wait()
        for stream in (sim.stdout, sim.stderr):
            if stream is not None:
                stream.close()


def test_started_vehicle_exits_with_its_starter():
    sim = start_sim("quad", ["--vehicle", "quad"])
    try:
        sim.proc.stdin.close()  # type: ignore[union-attr]  # what the kernel does when the starter dies
        sim.proc.wait(10)
        assert sim.proc.returncode == 0
    finally:
        sim.stop()


def test_realtime_state_age_shows_link_delay_and_old_states_never_win(fault_proxy):
    # 100 +- 50 ms each way: the age of the states the runner decides on is measured on the vehicle's
    # clock (TIMESYNC), so it shows the delay; reordered positions never replace newer ones
    # (the demo's R = 10 m game: at R = 3 m, 0.3 s of command delay can flip the outcome)
    delay = ("--delay-ms", "100", "--jitter-ms", "50", "--seed", "5")
    result, _ = _game(fault_proxy, delay, delay, lockstep=False, speedup=2.0, scenario={})
    assert result.get("error") is None, result.get("error")
    assert result["winner"] == "intruder"
    loop = result["loop"]
    assert 60.0 <= loop["setpoint_age_ms_median"] <= 400.0, loop
    links = result["links"]
    assert links["defender"]["rx_stale_position"] > 10  # reordered by the jitter, and dropped
    assert (
        100.0 <= links["defender"]["timesync_rtt_ms"] <= 400.0
    )  # shortest of the exchanges: 2 x (100 - 50) at least


def test_realtime_clean_game_decides_on_fresh_states_from_the_first_tick(fault_proxy):
    result, _ = _game(fault_proxy, (), (), lockstep=False, speedup=1.0)
    assert result.get("error") is None, result.get("error")
    loop = result["loop"]
    assert loop["setpoint_age_ms_max"] < 250.0, loop  # no stale state at the start (no warm-up in the game)
    assert result["t_final_s"] - result["first_order"]["t_final_s"] < 2.0
