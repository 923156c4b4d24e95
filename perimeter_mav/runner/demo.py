"""The demo and ``play``: one game on the built-in simulator, or on vehicles that are already running."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.router import GcsRouter
from perimeter_mav.link.tlog import LINK_DEFENDER_RX, LINK_INTRUDER_RX, TlogWriter
from perimeter_mav.link.vehicle_link import LocalState, VehicleLink
from perimeter_mav.records import GameResult
from perimeter_mav.runner.abort import AbortAction
from perimeter_mav.runner.game_runner import GameRunner
from perimeter_mav.runner.mux import Attachment
from perimeter_mav.runner.processes import SimPool, SimProcess, VehicleStart, sim_pair
from perimeter_mav.scenario import Scenario
from perimeter_mav.telemetry.base import Recorder

if TYPE_CHECKING:
    from perimeter_mav.runner.firmware import FirmwareAirframes, FirmwareVehicle, Kind, PhysicsOptions, Stack
    from perimeter_mav.runner.sitl import SitlProcess

Sensor = Callable[[LocalState], LocalState]


def write_result(path: str | Path, result: GameResult) -> None:
    """Write the result JSON atomically (a crash never leaves half a file)."""
    write_json(path, result.to_json())


def write_json(path: str | Path, data: object) -> None:
    """Write a JSON document atomically (numpy values as plain numbers)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=_json_default) + "\n", encoding="utf-8")
    os.replace(tmp, p)


def _json_default(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def start_homes(s: Scenario) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Geodetic homes (lat, lon, alt AMSL): the defender at the hemisphere's centre, the intruder at its start."""
    center = GeoOrigin(*s.center)
    a0 = s.r0_m * np.array([math.cos(s.psi0_rad), math.sin(s.psi0_rad), 0.0])
    return (s.center[0], s.center[1], s.center[2]), center.from_enu(a0)


def home_arg(home: tuple[float, float, float], heading_deg: float = 0.0) -> str:
    """``LAT,LON,ALT,HEADING`` as perimeter-sim's and ArduPilot SITL's ``--home`` take it."""
    return f"{home[0]:.9f},{home[1]:.9f},{home[2]:.3f},{heading_deg:g}"


def sim_homes(s: Scenario) -> tuple[str, str]:
    """``--home`` values: the defender at the hemisphere's centre, the intruder at its start point."""
    d, a = start_homes(s)
    return home_arg(d), home_arg(a)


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
    sensors: tuple[Sensor | None, Sensor | None] = (None, None),
    tlog: str | Path | None = None,
    gcs: str | None = None,
    firmware: tuple[FirmwareVehicle, FirmwareVehicle] | None = None,
    preflight: bool = True,
    on_abort: AbortAction = "hold",
) -> GameResult:
    """Connect to two vehicles and play the scenario; always returns a result.

    ``sensors``: the defender's and the intruder's sensor model (``VehicleLink(sensor=...)``), e.g. the
    experiments' seeded position noise. ``tlog``: write every frame of both links there
    (:class:`~perimeter_mav.link.tlog.TlogWriter`); ``gcs``: mirror both vehicles to a ground station at
    that endpoint and route its frames back (:class:`~perimeter_mav.link.router.GcsRouter`).
    ``firmware``: the two vehicles are real firmware on perimeter-sim's physics (the URLs are their
    firmware's): the game runs in lockstep through their physics processes' clock links.
    ``preflight``: check the vehicles before arming (False: skipped, logged); ``on_abort``: what Ctrl-C /
    SIGTERM does to the vehicles (a second Ctrl-C within 3 s lands them all).
    """
    warn_ = warn or log
    d = VehicleLink(defender_url, name="defender", signing_key=signing_key, sensor=sensors[0])
    a: VehicleLink | None = None
    writer: TlogWriter | None = None
    router: GcsRouter | None = None
    clock_links: list[VehicleLink] = []
    try:
        a = VehicleLink(intruder_url, name="intruder", signing_key=signing_key, sensor=sensors[1])
        attachments: list[Attachment] = []
        if tlog is not None:
            writer = TlogWriter(tlog, log=warn_)
            writer.attach(d, LINK_DEFENDER_RX)
            writer.attach(a, LINK_INTRUDER_RX)
            attachments.append(writer)
        if gcs is not None:
            router = GcsRouter(gcs, [d, a], log=warn_)
            attachments.append(router)
        timebase = None
        if firmware is not None:
            from perimeter_mav.runner.firmware import firmware_timebase

            timebase = firmware_timebase(firmware, clock_links)
        runner = GameRunner(
            s, d, a, lockstep=lockstep, recorder=recorder, log=log, warn=warn, center=center,
            attachments=attachments, timebase=timebase, preflight=preflight, on_abort=on_abort,
        )  # fmt: skip
        result = runner.run()
        result.defender_url, result.intruder_url = defender_url, intruder_url
        if router is not None:
            router.close()
            result.gcs = router.summary()
        if writer is not None:
            writer.close()
            result.tlog = writer.summary()
        return result
    finally:
        if router is not None:
            router.close()
        if writer is not None:
            writer.close()
        d.close()
        if a is not None:
            a.close()
        for link in clock_links:
            link.close()


def start_sitl_pair(
    procs: list[SitlProcess],
    autopilot: str,
    sitl_dir: str | Path,
    defender_home: tuple[str, tuple[float, float, float]],
    intruder_home: tuple[str, tuple[float, float, float]],
    speedup: float,
) -> None:
    """Start a real SITL defender and intruder from a build, appending each to ``procs`` as it comes up.

    ArduPilot: a Copter and a Rover (``--home`` strings); PX4: an SIH quad and ackermann rover (home
    tuples). The caller stops what ``procs`` holds, whatever happens here.
    """
    from perimeter_mav.runner.sitl import (
        ArduPilotBuild,
        PX4Build,
        free_instance,
        free_px4_instance,
        start_ardupilot,
        start_px4,
    )

    if autopilot == "ardupilot":
        build = ArduPilotBuild.find(sitl_dir)
        n = free_instance()
        procs.append(
            start_ardupilot(
                "defender",
                build,
                vehicle="copter",
                instance=n,
                home=defender_home[0],
                speedup=speedup,
                sysid=1,
            )
        )
        procs.append(
            start_ardupilot(
                "intruder",
                build,
                vehicle="rover",
                instance=free_instance(n + 1),
                home=intruder_home[0],
                speedup=speedup,
                sysid=2,
            )
        )
        return
    px4 = PX4Build.find(sitl_dir)
    n = free_px4_instance()
    procs.append(start_px4("defender", px4, model="quad", instance=n, home=defender_home[1], speedup=speedup))
    m = free_px4_instance(n + 1)
    procs.append(
        start_px4("intruder", px4, model="rover", instance=m, home=intruder_home[1], speedup=speedup)
    )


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
    sensors: tuple[Sensor | None, Sensor | None] = (None, None),
    seed: int = 0,
    thrust_scale: float = 1.0,
    motor_tau_scale: float = 1.0,
    pool: SimPool | None = None,
    tlog: str | Path | None = None,
    gcs: str | None = None,
    on_abort: AbortAction = "hold",
) -> GameResult:
    """Play the scenario on two perimeter-sim processes: fresh ones, or a ``pool``'s pair reset for it.

    Without a pool (or in realtime) the processes are started for this game and stopped after it; with one
    (lockstep) they come from it, reset to this game's start.

    ``extra_sim_args`` go to both vehicles, ``defender_args`` / ``intruder_args`` to one (e.g.
    ``("--fdm=jsbsim",)`` for the defender: the rover has one model only). ``seed`` is both vehicles' model
    seed (the wind's too, unless the wind spec pins its own); ``thrust_scale`` / ``motor_tau_scale`` are
    the defender's motor tolerances. A game on a reset pair gives, bit for bit, the result of a fresh pair.
    """
    d_home, a_home = start_homes(s)
    clock = ["--lockstep"] if lockstep else ["--speedup", f"{speedup:g}"]
    intruder_vehicle = "rover" if s.intruder_vehicle == "rover" else "quad"
    d_static = sim_args("quad", autopilot, 0, 1, [*clock, *extra_sim_args, *defender_args])
    a_static = sim_args(
        intruder_vehicle, intruder_autopilot or autopilot, 1, 2, [*clock, *extra_sim_args, *intruder_args]
    )
    d_setup = VehicleStart(home_arg(d_home), seed, thrust_scale, motor_tau_scale)
    a_setup = VehicleStart(home_arg(a_home), seed)

    def play(dp: SimProcess, ap: SimProcess) -> GameResult:
        how = "lockstep" if lockstep else f"x{speedup:g}"
        log(f"vehicles up: defender {dp.url}, intruder {ap.url} ({how})")
        result = play_on_links(
            s,
            dp.url,
            ap.url,
            lockstep=lockstep,
            recorder=recorder,
            log=log,
            warn=warn,
            sensors=sensors,
            tlog=tlog,
            gcs=gcs,
            on_abort=on_abort,
        )
        result.autopilot = {"defender": autopilot, "intruder": intruder_autopilot or autopilot}
        result.vehicles = {"defender": dp.ready_line, "intruder": ap.ready_line}
        return result

    if pool is not None and lockstep:
        return pool.play((d_static, d_setup), (a_static, a_setup), play)
    with sim_pair([*d_static, *d_setup.args()], [*a_static, *a_setup.args()]) as (dp, ap):
        return play(dp, ap)


def sim_args(vehicle: str, autopilot: str, instance: int, sysid: int, rest: Sequence[str]) -> list[str]:
    """A perimeter-sim command line (without its home and seed, which a reset changes)."""
    return [
        "--vehicle",
        vehicle,
        "--autopilot",
        autopilot,
        "--instance",
        str(instance),
        "--sysid",
        str(sysid),
        *rest,
    ]


def run_sitl_game(
    s: Scenario,
    *,
    autopilot: str,
    sitl_dir: str | Path,
    speedup: float = 1.0,
    recorder: Recorder | None = None,
    log: Callable[[str], None] = print,
    warn: Callable[[str], None] | None = None,
    tlog: str | Path | None = None,
    gcs: str | None = None,
    physics: PhysicsOptions | None = None,
    airframes: FirmwareAirframes | None = None,
    on_abort: AbortAction = "hold",
) -> GameResult:
    """Play the scenario on real SITL vehicles started from a build.

    ArduPilot: Copter defender and Rover intruder; PX4: a quad and a rover. On the stack's own physics
    (``physics`` None: ArduPilot's SITL models, PX4's SIH quad and ackermann rover) in realtime at
    ``speedup``; or on perimeter-sim's physics (``physics``: its options; ``airframes``: the project's
    airframe files) in lockstep, as fast as the machine allows (docs/firmware-physics.md). The vehicles are
    always stopped afterwards, Ctrl-C included.
    """
    if physics is not None:
        assert airframes is not None, "perimeter-sim's physics needs the project's airframe files"
        return _run_firmware_game(
            s, autopilot, sitl_dir, physics, airframes, recorder, log, warn, tlog, gcs, on_abort=on_abort
        )
    d_home, a_home = start_homes(s)
    procs: list[SitlProcess] = []
    try:
        start_sitl_pair(
            procs, autopilot, sitl_dir, (home_arg(d_home), d_home), (home_arg(a_home), a_home), speedup
        )
        log(
            f"vehicles up: defender {procs[0].url} ({procs[0].ready_line}), intruder {procs[1].url} "
            f"({procs[1].ready_line}); waiting for them to boot"
        )
        result = play_on_links(
            s,
            procs[0].url,
            procs[1].url,
            lockstep=False,
            recorder=recorder,
            log=log,
            warn=warn,
            tlog=tlog,
            gcs=gcs,
            on_abort=on_abort,
        )
        result.autopilot = {"defender": f"{autopilot} SITL", "intruder": f"{autopilot} SITL"}
        result.vehicles = {"defender": procs[0].ready_line, "intruder": procs[1].ready_line}
        return result
    finally:
        for p in reversed(procs):
            p.stop()


def _run_firmware_game(
    s: Scenario,
    autopilot: str,
    sitl_dir: str | Path,
    physics: PhysicsOptions,
    airframes: FirmwareAirframes,
    recorder: Recorder | None,
    log: Callable[[str], None],
    warn: Callable[[str], None] | None,
    tlog: str | Path | None,
    gcs: str | None,
    on_abort: AbortAction = "hold",
) -> GameResult:
    """The game on real firmware over perimeter-sim's physics, in lockstep (see :func:`run_sitl_game`)."""
    from perimeter_mav.runner.firmware import VehicleSpec, start_firmware_vehicles, stop_all

    stack: Stack = "ardupilot" if autopilot == "ardupilot" else "px4"
    d_home, a_home = start_homes(s)
    intruder_kind: Kind = "rover" if s.intruder_vehicle == "rover" else "quad"
    vehicles: list[FirmwareVehicle] = []
    try:
        specs = [
            VehicleSpec("defender", "quad", d_home, sysid=1),
            VehicleSpec("intruder", intruder_kind, a_home, sysid=2),
        ]
        vehicles = start_firmware_vehicles(stack, sitl_dir, specs, airframes=airframes, options=physics)
        dv, av = vehicles
        log(
            f"vehicles up: defender {dv.url} ({dv.ready_line}), intruder {av.url} ({av.ready_line}); "
            "waiting for them to boot (lockstep)"
        )
        result = play_on_links(
            s, dv.url, av.url, lockstep=True, recorder=recorder, log=log, warn=warn, tlog=tlog, gcs=gcs,
            firmware=(dv, av), on_abort=on_abort,
        )  # fmt: skip
        name = f"{autopilot} SITL on perimeter-sim ({physics.fdm})"
        result.autopilot = {"defender": name, "intruder": name}
        result.vehicles = {"defender": dv.ready_line, "intruder": av.ready_line}
        return result
    finally:
        stop_all(vehicles)
