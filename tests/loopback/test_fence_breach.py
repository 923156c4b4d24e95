"""The fence on the autopilot holds when someone else pushes the defender out, and the runner says so.

A game is played with the real CLI on two realtime perimeter-sim processes; after "game start" a second
MAVLink client (system 254) streams the defender a setpoint that leaves the fence: a velocity north on
ArduPilot (ArduCopter drops position targets outside its fence; avoidance is off so that the fence's action
fires, as on real SITL), a position 100 m north on PX4 (which follows it). The autopilot's own fence action
must fire (ArduPilot: land at once; PX4: hold 5 s, then land, the runner not touching it meanwhile), the
defender stay within the fence radius + 10 m, and the game end with ``fence_breached`` and the autopilot's
words within 2 s, the intruder held, exit code 1. The fence and parameters are restored after an ordinary
game (tests/loopback/test_game_runner.py reads them back); here they stay on the breached vehicle.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from perimeter_mav.link import VehicleLink
from perimeter_mav.runner.demo import sim_homes
from perimeter_mav.runner.processes import sim_pair
from perimeter_mav.scenario import from_mapping

pytestmark = pytest.mark.loopback
REPO = Path(__file__).resolve().parents[2]
# a slow intruder the defender never captures (capture radius 0): the game lasts about 15 s, long enough for
# the push (at the game's speed cap, 1.6 m/s) to reach the fence
SMALL_TOML = (
    "[game]\nR_m = 3.0\nr0_over_R = 2.0\nnu = 0.25\ncapture_radius_m = 0.0\n"
    "[defender]\ntakeoff_altitude_m = 2.0\n[intruder]\nspeed_mps = 0.2\n"
)
FENCE_R = 17.0  # the scenario's default: max(4 R, r0) + 5
WORDS = {"ardupilot": "Polygon fence breached", "px4": "Geofence: approaching or outside geofence"}


class Rogue:
    """A second client pushing the defender north (velocity or a far position) and watching how far it goes."""

    def __init__(self, url: str, autopilot: str) -> None:
        self.link = VehicleLink(url, name="rogue", source_system=254)
        self.autopilot = autopilot
        self.max_m = 0.0
        self.modes: list[str] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        link = self.link
        next_hb = 0.0
        while not self.stop.is_set():
            if time.monotonic() > next_hb:
                link.send_gcs_heartbeat()
                next_hb = time.monotonic() + 1.0
            # flooding (200 Hz against the runner's 20 Hz), climbing a little so that it never lands
            if self.autopilot == "ardupilot":
                link.send_local_setpoint(None, np.array([3.0, 0.0, -0.3]))
            else:
                link.send_local_setpoint(np.array([100.0, 0.0, -4.0]))
            link.wait(0.005)
            if link.local is not None:
                self.max_m = max(self.max_m, math.hypot(*link.local.pos_ned_m[:2]))
            if not self.modes or self.modes[-1] != link.mode_name:
                self.modes.append(link.mode_name)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_a_second_client_pushing_the_defender_out_meets_the_autopilots_fence(tmp_path, autopilot):
    path = tmp_path / "small.toml"
    path.write_text(SMALL_TOML)
    d_home, a_home = sim_homes(from_mapping({"game": {"R_m": 3.0, "r0_over_R": 2.0}}))
    common = ["--autopilot", autopilot, "--speedup", "2"]
    avoid = ["--param", "AVOID_ENABLE=0"] if autopilot == "ardupilot" else []
    with sim_pair(
        ["--vehicle", "quad", "--sysid", "1", f"--home={d_home}", *common, *avoid],
        ["--vehicle", "rover", "--sysid", "2", f"--home={a_home}", *common],
    ) as (d, a):
        out = tmp_path / "r.json"
        proc = subprocess.Popen(
            [sys.executable, "-m", "perimeter_mav.cli", "play", str(path), "--defender", d.url,
             "--intruder", a.url, "--json", str(out)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, start_new_session=True,
        )  # fmt: skip
        rogue = Rogue(d.url, autopilot)
        try:
            rogue.link.connect(10.0)
            assert proc.stdout is not None
            for line in proc.stdout:
                if "game start" in line:
                    break
            rogue.thread.start()
            stdout, stderr = proc.communicate(timeout=90)
            time.sleep(8.0)  # PX4 holds 5 s (sim time: 2.5 s here) before its landing; then it descends
        finally:
            rogue.stop.set()
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            rogue.thread.join(5)
            rogue.link.close()
    assert proc.returncode == 1, (rogue.max_m, rogue.modes, stdout + stderr)
    result = json.loads(out.read_text())
    assert result["terminal_event"] == "fence_breached", result.get("error")
    assert WORDS[autopilot] in result["error"] and result["error"].startswith("defender:")
    events = result["events"]
    texts = [e["text"] for e in events]
    t_said = next(e["t_s"] for e in events if e["text"] == f"defender says: {WORDS[autopilot]}")
    t_end = next(e["t_s"] for e in events if e["level"] == "error")
    assert t_end - t_said <= 2.0, (t_said, t_end)  # the runner's verdict within 2 s of the autopilot's
    assert "intruder: holding in HOLD" in texts or "intruder: holding in AUTO.LOITER" in texts
    assert not any(t.startswith("defender: holding") for t in texts)  # left to its autopilot
    assert any(t.startswith("defender: left to the autopilot") for t in texts)
    assert rogue.max_m <= FENCE_R + 10.0, rogue.max_m
    land = "LAND" if autopilot == "ardupilot" else "AUTO.LAND"
    assert rogue.modes[-1] == land, rogue.modes  # the autopilot's own action carried out, untouched
    if autopilot == "px4":
        assert "AUTO.LOITER" in rogue.modes  # PX4 held first (COM_FAIL_ACT_T), then landed
        assert any("Failsafe activated: entering Hold" in t for t in texts)
