"""Stopping everything on real ArduPilot SITL (issue 26): Ctrl-C with ``--on-abort land``, and a second Ctrl-C.

``perimeter-mav play`` gets SIGINT 2 s into the game (the long game of tests/sitl/flight.py: the copter is
flying). The copter must end on the ground and disarmed (its own LAND: it disarms itself on touching down),
as a second ground station on SERIAL1 sees it, and the runner send no SET_POSITION_TARGET_* after the signal
(its --tlog: every frame it sent, stamped with the wall clock) but, with ``hold``, the hold itself: one
zero-velocity target where each vehicle is before its hold mode. With ``--on-abort hold`` (the copter
would brake and hover) a second SIGINT 0.5 s after the first lands both vehicles at once (the rover's land
mode is its HOLD).
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from perimeter_mav.geo import GeoOrigin
from tests.sitl.flight import (
    Watcher,
    drain,
    kill_group,
    start_cli,
    start_pair,
    wait_for_line,
    write_long_scenario,
)

pytestmark = [pytest.mark.sitl, pytest.mark.slow, pytest.mark.timeout(900)]
RUNNER_SYSID = 255
TARGETS = ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT")


def runner_setpoints_after(tlog: Path, t_unix_s: float) -> tuple[int, list]:
    """How many SET_POSITION_TARGET_* the runner (system 255) sent before ``t_unix_s``, and those after it."""
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    before, after = 0, []
    while (msg := log.recv_match(type=list(TARGETS))) is not None:
        if msg.get_srcSystem() != RUNNER_SYSID:
            continue
        if msg._timestamp < t_unix_s:
            before += 1
        else:
            after.append(msg)
    return before, after


def _landed_and_disarmed(w: Watcher, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    link = w.link
    while time.monotonic() < deadline:
        link.wait(0.1)
        hb = link.heartbeat
        if hb is not None and not hb.armed and link.landed_state in (None, 1):
            return True
    return False


@pytest.mark.parametrize(("on_abort", "presses"), [("land", 1), ("hold", 2)])
def test_ctrl_c_lands_the_copter_and_no_setpoint_follows(
    on_abort, presses, ardupilot_build, sitl_procs, tmp_path
):
    scenario = write_long_scenario(tmp_path)
    s, d, a = start_pair("ardupilot", ardupilot_build, sitl_procs, scenario, speedup=1.0)
    out, tlog = tmp_path / "r.json", tmp_path / "game.tlog"
    seen: list[str] = []
    with Watcher(d.second_endpoint, GeoOrigin(*s.center)) as w:
        w.connect()
        proc = start_cli("play", str(scenario), "--defender", d.url, "--intruder", a.url, "--json", str(out),
                         "--tlog", str(tlog), "--on-abort", on_abort)  # fmt: skip
        try:
            assert wait_for_line(proc, "game start", seen), "".join(seen)
            drain(proc, seen)
            time.sleep(2.0)
            t_sig = time.time()
            proc.send_signal(signal.SIGINT)
            if presses == 2:
                time.sleep(0.5)
                proc.send_signal(signal.SIGINT)
            proc.wait(120)
            down = _landed_and_disarmed(w, 90.0)
            t_down = time.time() - t_sig
            modes = list(w.link.statustexts)
        finally:
            kill_group(proc)
    stderr = proc.stderr.read() if proc.stderr is not None else ""
    assert out.exists(), "".join(seen)[-4000:] + stderr[-4000:]
    result = json.loads(out.read_text())
    before, after = runner_setpoints_after(tlog, t_sig)
    texts = [e["text"] for e in result["events"]]
    print(f"{presses} press(es): exit {proc.returncode}, {result['terminal_event']}; on the ground and disarmed "
          f"{t_down:.1f} s after the signal: {down}; runner setpoints {before} before, {len(after)} after")  # fmt: skip
    assert proc.returncode != 0
    assert result["terminal_event"] == "interrupted", result.get("error")
    assert down, [st.text for st in modes][-10:]
    assert before > 0
    if on_abort == "land":
        assert after == [], after
    else:  # the hold itself: one zero-velocity target where each vehicle is, then its hold mode, no more
        assert len(after) <= 2 and {m.target_system for m in after} <= {1, 2}, after
        assert all((m.vx, m.vy, m.vz) == (0.0, 0.0, 0.0) for m in after), after
    if presses == 1:
        assert "defender: abort: land, in LAND" in texts, texts[-15:]
        assert "intruder: abort: land, in HOLD" in texts, texts[-15:]
    else:
        assert "second Ctrl-C: landing every vehicle at once" in texts, texts[-15:]
        assert "defender: land now: LAND accepted (second Ctrl-C)" in texts, texts[-15:]
        assert "intruder: land now: HOLD accepted (second Ctrl-C)" in texts, texts[-15:]
