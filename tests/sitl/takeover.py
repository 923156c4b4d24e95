"""What the real-SITL tests share: a pilot on a second ground-station link taking the defender over."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from importlib.resources import files
from pathlib import Path
from typing import Any

from perimeter_mav.link import VehicleLink
from perimeter_mav.mavwire import mavlink2 as M
from perimeter_mav.runner.sitl import SitlProcess

REPO = Path(__file__).resolve().parents[2]
DEMO = str(files("mission") / "demo.toml")


def pilot_takes_over(
    d: SitlProcess, a: SitlProcess, out: Path, action: str, rtl_mode: str
) -> tuple[Any, float]:
    """``play`` the demo on a started pair; 1 s into the game a pilot on the defender's second link (another
    ground station, system 254) disarms it (forced, in flight) or switches it to ``rtl_mode``.

    Returns the runner's exit code with its result JSON, and the wall time from the pilot's command to the
    runner's exit.
    """
    proc = subprocess.Popen(
        [sys.executable, "-m", "perimeter_mav.cli", "play", DEMO, "--defender", d.url, "--intruder", a.url,
         "--json", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        start_new_session=True,
    )  # fmt: skip
    pilot = VehicleLink(d.second_endpoint, name="pilot", source_system=254)
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            if "game start" in line:
                break
        time.sleep(1.0)
        pilot.connect(10.0)
        if action == "disarm":
            pilot.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196))
        else:
            pilot.send_set_mode(rtl_mode)
        t_sent = time.monotonic()
        proc.wait(60)
        reaction_wall_s = time.monotonic() - t_sent
    finally:
        pilot.close()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return (proc.returncode, json.loads(out.read_text())), reaction_wall_s
