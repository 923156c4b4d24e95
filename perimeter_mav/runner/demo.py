"""The demo and ``play``: one game on the built-in simulator, or on vehicles that are already running."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.runner.game_runner import GameRunner
from perimeter_mav.runner.processes import sim_pair
from perimeter_mav.runner.scenario import Scenario
from perimeter_mav.telemetry.base import Recorder


def write_result(path: str | Path, result: dict[str, Any]) -> None:
    """Write the result JSON atomically (a crash never leaves half a file)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(json.dumps(result, indent=2, default=_json_default) + "\n", encoding="utf-8")
    os.replace(tmp, p)


def _json_default(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def sim_homes(s: Scenario) -> tuple[str, str]:
    """``--home`` values: the defender at the hemisphere's centre, the intruder at its start point."""
    center = GeoOrigin(*s.center)
    a0 = s.r0_m * np.array([math.cos(s.psi0_rad), math.sin(s.psi0_rad), 0.0])
    lat, lon, alt = center.from_enu(a0)
    d_home = f"{s.center[0]:.9f},{s.center[1]:.9f},{s.center[2]:.3f},0"
    a_home = f"{lat:.9f},{lon:.9f},{alt:.3f},0"
    return d_home, a_home


def play_on_links(
    s: Scenario,
    defender_url: str,
    intruder_url: str,
    *,
    lockstep: bool,
    recorder: Recorder | None = None,
    log: Callable[[str], None] = print,
    warn: Callable[[str], None] | None = None,
    center: tuple[float, float, float] | None = None,
    signing_key: str | None = None,
) -> dict[str, Any]:
    """Connect to two vehicles and play the scenario; always returns a result dict."""
    d = VehicleLink(defender_url, name="defender", signing_key=signing_key)
    try:
        a = VehicleLink(intruder_url, name="intruder", signing_key=signing_key)
    except BaseException:
        d.close()
        raise
    try:
        runner = GameRunner(s, d, a, lockstep=lockstep, recorder=recorder, log=log, warn=warn, center=center)
        result = runner.run()
        result["defender_url"], result["intruder_url"] = defender_url, intruder_url
        return result
    finally:
        d.close()
        a.close()


def run_sim_game(
    s: Scenario,
    *,
    lockstep: bool = True,
    speedup: float = 1.0,
    autopilot: str = "ardupilot",
    intruder_autopilot: str | None = None,
    recorder: Recorder | None = None,
    log: Callable[[str], None] = print,
    warn: Callable[[str], None] | None = None,
    extra_sim_args: tuple[str, ...] = (),
    defender_args: tuple[str, ...] = (),
    intruder_args: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Start two perimeter-sim processes, play the scenario on them, stop them.

    ``extra_sim_args`` go to both vehicles, ``defender_args`` / ``intruder_args`` to one (e.g.
    ``("--fdm=jsbsim",)`` for the defender: the rover has one model only).
    """
    d_home, a_home = sim_homes(s)
    clock = ["--lockstep"] if lockstep else ["--speedup", f"{speedup:g}"]
    intruder_vehicle = "rover" if s.intruder_vehicle == "rover" else "quad"
    d_args = [
        "--vehicle",
        "quad",
        "--autopilot",
        autopilot,
        "--instance",
        "0",
        "--sysid",
        "1",
        f"--home={d_home}",
        *clock,
        *extra_sim_args,
        *defender_args,
    ]
    a_args = [
        "--vehicle",
        intruder_vehicle,
        "--autopilot",
        intruder_autopilot or autopilot,
        "--instance",
        "1",
        "--sysid",
        "2",
        f"--home={a_home}",
        *clock,
        *extra_sim_args,
        *intruder_args,
    ]
    with sim_pair(d_args, a_args) as (dp, ap):
        log(
            f"vehicles up: defender {dp.url}, intruder {ap.url} ({'lockstep' if lockstep else f'x{speedup:g}'})"
        )
        result = play_on_links(s, dp.url, ap.url, lockstep=lockstep, recorder=recorder, log=log, warn=warn)
        result["autopilot"] = {"defender": autopilot, "intruder": intruder_autopilot or autopilot}
        result["vehicles"] = {"defender": dp.ready_line, "intruder": ap.ready_line}
        return result
