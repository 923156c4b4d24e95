"""What the flight-readiness SITL tests share: a started pair, the CLI run, and a second client that watches.

The second client (:class:`Watcher`, system 254) is another ground station on the defender's second link
(ArduPilot SERIAL1, PX4's GCS link): it reads what the autopilot keeps (fence items, parameters) before
and after a game, measures how far from the hemisphere's centre the vehicle goes, and on request pushes it
with its own GUIDED / OFFBOARD setpoints (a position far outside the fence, or a velocity), as a buggy or
hostile program on the same radio would.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link import VehicleLink
from perimeter_mav.link.errors import LinkError
from perimeter_mav.link.missions import MissionItem
from perimeter_mav.link.profiles import profile_for
from perimeter_mav.runner.demo import home_arg, start_homes
from perimeter_mav.runner.sitl import (
    SitlProcess,
    free_instance,
    free_px4_instance,
    start_ardupilot,
    start_px4,
)
from perimeter_mav.scenario import Scenario, load_scenario
from tests.sitl.takeover import REPO

Autopilot = Literal["ardupilot", "px4"]
# a slow intruder the defender never captures (capture radius 0): the game lasts long enough for a push at
# the game's speed cap (2 x 0.8 m/s) to reach the fence (17 m: max(4 R, r0) + 5)
LONG_TOML = (
    "[game]\nR_m = 3.0\nr0_over_R = 2.0\nnu = 0.25\ncapture_radius_m = 0.0\n"
    "[defender]\ntakeoff_altitude_m = 2.0\n[intruder]\nspeed_mps = 0.2\n"
)


def write_long_scenario(tmp_path: Path, extra: str = "") -> Path:
    """The long game (:data:`LONG_TOML`) as a scenario file, ``extra`` TOML appended."""
    path = tmp_path / "long.toml"
    path.write_text(LONG_TOML + extra)
    return path


def start_pair(
    autopilot: Autopilot,
    build,
    procs: list[SitlProcess],
    scenario: Path | str,
    *,
    speedup: float = 1.0,
    defender_params: dict[str, float] | None = None,
    intruder_params: dict[str, float] | None = None,
    defender_home: tuple[float, float, float] | None = None,
) -> tuple[Scenario, SitlProcess, SitlProcess]:
    """Start the defender (a copter / SIH quad) and the intruder (a rover) where ``scenario`` expects them."""
    s = load_scenario(str(scenario))
    d_home, a_home = start_homes(s)
    if defender_home is not None:
        d_home = defender_home
    if autopilot == "ardupilot":
        n = free_instance()
        procs.append(start_ardupilot("defender", build, vehicle="copter", instance=n, home=home_arg(d_home),
                                     speedup=speedup, sysid=1, params=defender_params))  # fmt: skip
        procs.append(start_ardupilot("intruder", build, vehicle="rover", instance=free_instance(n + 1),
                                     home=home_arg(a_home), speedup=speedup, sysid=2,
                                     params=intruder_params))  # fmt: skip
    else:
        n = free_px4_instance()
        procs.append(start_px4("defender", build, model="quad", instance=n, home=d_home, speedup=speedup))
        m = free_px4_instance(n + 1)
        procs.append(start_px4("intruder", build, model="rover", instance=m, home=a_home, speedup=speedup))
    return s, procs[-2], procs[-1]


def start_cli(*args: str) -> subprocess.Popen[str]:
    """``perimeter-mav ARGS`` in its own process group, stdout and stderr piped."""
    return subprocess.Popen(
        [sys.executable, "-m", "perimeter_mav.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        start_new_session=True,
    )


def wait_for_line(proc: subprocess.Popen[str], needle: str, seen: list[str]) -> bool:
    """Read the runner's stdout until a line holds ``needle`` (True) or it ends (False); lines into ``seen``."""
    assert proc.stdout is not None
    for line in proc.stdout:
        seen.append(line)
        if needle in line:
            return True
    return False


def drain(proc: subprocess.Popen[str], seen: list[str]) -> threading.Thread:
    """Go on reading the runner's stdout in a thread (a full pipe would stall it)."""
    assert proc.stdout is not None
    out = proc.stdout

    def run() -> None:
        for line in out:
            seen.append(line)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def kill_group(proc: subprocess.Popen[str]) -> None:
    """SIGKILL the process group if it still runs, and reap it."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(30)


class Watcher:
    """A second ground station on one vehicle (module docstring); a context manager that closes its link."""

    def __init__(self, url: str, center: GeoOrigin) -> None:
        self.link = VehicleLink(url, name="watcher", source_system=254)
        self.center = center
        self.max_m = 0.0
        self.modes: list[str] = []
        self.push: tuple[Literal["position", "velocity"], np.ndarray] | None = None
        self.push_started_s: float | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> Watcher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
        self.link.close()

    def connect(self, timeout_s: float = 60.0) -> None:
        """Its heartbeat, and GLOBAL_POSITION_INT / heartbeats at a useful rate on this link."""
        hb = self.link.connect(timeout_s)
        self.profile = profile_for(hb.autopilot, hb.mav_type)
        for msg_id, hz in ((33, 10.0), (32, 10.0), (0, 2.0), (245, 2.0)):  # GLOBAL_POSITION_INT, LOCAL_, ...
            with contextlib.suppress(LinkError):
                self.link.request_interval(msg_id, hz, required=False)

    # ----------------------------------------------------------------- what the autopilot keeps
    def fence(self) -> list[MissionItem]:
        """The fence items on the vehicle (download)."""
        return self.link.download_mission()

    def params(self, names: Sequence[str]) -> dict[str, float | None]:
        """Those parameters as the vehicle reads them."""
        return self.link.get_params(list(names))

    def fence_and_speed_params(self, action: str = "land") -> list[str]:
        """The names of every parameter the runner changes for a game on this vehicle (fence and speed)."""
        return [*self.profile.fence_params(action, 10.0), *(n for n, _ in self.profile.speed_params)]

    # ----------------------------------------------------------------- watching, pushing
    def distance_m(self) -> float | None:
        """Horizontal distance of the vehicle from the hemisphere's centre (GLOBAL_POSITION_INT)."""
        g = self.link.global_pos
        if g is None:
            return None
        ned = self.center.to_ned(g[0], g[1], self.center.alt_m)
        return math.hypot(float(ned[0]), float(ned[1]))

    def start(self) -> None:
        """Watch (and push, when :attr:`push` is set) in a thread until :meth:`stop`."""
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def push_position_north(self, north_m: float) -> None:
        """From now on, a position target ``north_m`` north of its local origin at its altitude, at 50 Hz."""
        local = self.link.local
        down = float(local.pos_ned_m[2]) if local is not None else -2.0
        self.push = ("position", np.array([north_m, 0.0, down]))
        self.push_started_s = time.monotonic()

    def push_velocity_north(self, speed_mps: float) -> None:
        """From now on, a velocity target north (slightly up, so that it never lands), at 50 Hz."""
        self.push = ("velocity", np.array([speed_mps, 0.0, -0.2]))
        self.push_started_s = time.monotonic()

    def _run(self) -> None:
        link = self.link
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now > next_hb:
                link.send_gcs_heartbeat()
                next_hb = now + 1.0
            if self.push is not None:
                kind, v = self.push
                if kind == "position":
                    link.send_local_setpoint(v)
                else:
                    link.send_local_setpoint(None, v)
            link.wait(0.02)
            d = self.distance_m()
            if d is not None:
                self.max_m = max(self.max_m, d)
            if link.heartbeat is not None and (not self.modes or self.modes[-1] != link.mode_name):
                self.modes.append(link.mode_name)

    def stop(self) -> None:
        """Stop watching and pushing."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)
            self._thread = None
