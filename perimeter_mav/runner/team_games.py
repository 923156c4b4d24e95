"""Team games on vehicles: on running vehicles (``play --vehicle NAME=URL``), on perimeter-sim, on real SITL.

Where the vehicles boot (:func:`team_homes`): every intruder at its start point; a lone defender at the
hemisphere's centre (the paper's set-up, the one-vs-one demo's); a team's defenders each below its own start
point (N copters cannot share the centre: each climbs straight up, then onto the hemisphere).

On perimeter-sim (:func:`run_team_sim_game`) a team is two processes, the defenders in one (``--count N``) and
the intruders in the other (``--count M``), so that they step side by side on two cores; system ids 1..N for
the defenders, N+1..N+M for the intruders. With a pool (lockstep) the processes are reused between games,
every vehicle reset to its start.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.router import GcsRouter
from perimeter_mav.link.tlog import LINK_DEFENDER_RX, LINK_INTRUDER_RX, TlogWriter
from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.records import TeamResult
from perimeter_mav.runner.abort import AbortAction
from perimeter_mav.runner.demo import home_arg, sim_args
from perimeter_mav.runner.mux import Attachment
from perimeter_mav.runner.processes import (
    SimPool,
    SimProcess,
    VehicleStart,
    start_args,
    start_sims,
)
from perimeter_mav.runner.separation import SeparationRule
from perimeter_mav.runner.team_runner import TeamRunner
from perimeter_mav.team_scenario import TeamScenario
from perimeter_mav.telemetry.base import TeamRecorderProtocol

if TYPE_CHECKING:
    from perimeter_mav.runner.sitl import SitlProcess

Home = tuple[float, float, float]


def team_homes(ts: TeamScenario) -> dict[str, Home]:
    """Every player's geodetic home (lat, lon, alt AMSL): see the module docstring."""
    center = GeoOrigin(*ts.base.center)
    homes: dict[str, Home] = {}
    for p in ts.defenders:
        x, y, _ = p.start_g_m
        if len(ts.defenders) == 1:
            homes[p.name] = (ts.base.center[0], ts.base.center[1], ts.base.center[2])
        else:
            homes[p.name] = center.from_enu((x, y, 0.0))
    for p in ts.intruders:
        x, y, _ = p.start_g_m
        homes[p.name] = center.from_enu((x, y, 0.0))
    return homes


def play_team_on_links(
    ts: TeamScenario,
    urls: Mapping[str, str],
    *,
    lockstep: bool,
    team_recorder: TeamRecorderProtocol | None = None,
    log: Callable[[str], None] = print,
    warn: Callable[[str], None] | None = None,
    center: tuple[float, float, float] | None = None,
    signing_key: str | None = None,
    tlog: str | Path | None = None,
    gcs: str | None = None,
    separation: SeparationRule | None = None,
    on_vehicle_lost: str | None = None,
    preflight: bool = True,
    on_abort: AbortAction = "hold",
) -> TeamResult:
    """Connect to every player's vehicle (``urls``: by the player's name) and play; always returns a result.

    ``tlog``: one .tlog of every frame of every link (the vehicles told apart by their system ids; the
    defenders' received frames marked link 0, the intruders' link 1); ``gcs``: every vehicle mirrored to one
    ground station at that endpoint and its frames routed back. ``preflight``: check the vehicles before
    arming (False: skipped, logged); ``on_abort``: what Ctrl-C / SIGTERM does to them.
    """
    warn_ = warn or log
    links: dict[str, VehicleLink] = {}
    writer: TlogWriter | None = None
    router: GcsRouter | None = None
    try:
        for p in ts.players:
            links[p.name] = VehicleLink(urls[p.name], name=p.name, signing_key=signing_key)
        attachments: list[Attachment] = []
        if tlog is not None:
            writer = TlogWriter(tlog, log=warn_)
            for p in ts.players:
                writer.attach(links[p.name], LINK_DEFENDER_RX if p.role == "defender" else LINK_INTRUDER_RX)
            attachments.append(writer)
        if gcs is not None:
            router = GcsRouter(gcs, list(links.values()), log=warn_)
            attachments.append(router)
        runner = TeamRunner(
            ts,
            links,
            lockstep=lockstep,
            team_recorder=team_recorder,
            log=log,
            warn=warn,
            center=center,
            attachments=attachments,
            separation=separation,
            on_vehicle_lost=on_vehicle_lost,
            preflight=preflight,
            on_abort=on_abort,
        )
        result = runner.play()
        if team_recorder is not None:
            team_recorder.finish(result)
        extra: dict[str, object] = {"urls": dict(urls)}
        if router is not None:
            router.close()
            extra["gcs"] = router.summary()
        if writer is not None:
            writer.close()
            extra["tlog"] = writer.summary()
        return _with(result, extra)
    finally:
        if router is not None:
            router.close()
        if writer is not None:
            writer.close()
        for link in links.values():
            link.close()


def _with(result: TeamResult, extra: Mapping[str, object]) -> TeamResult:
    """The result with where it ran (``extra``: urls, processes, tlog, gcs) beside it."""
    from dataclasses import replace

    return replace(result, where={**result.where, **extra})


def team_sim_processes(
    ts: TeamScenario,
    *,
    lockstep: bool,
    speedup: float,
    autopilot: str,
    seed: int,
    extra_args: Sequence[str],
    defender_args: Sequence[str],
) -> list[tuple[list[str], list[VehicleStart]]]:
    """The two perimeter-sim processes of a team game: static command lines and each vehicle's start."""
    homes = team_homes(ts)
    clock = ["--lockstep"] if lockstep else ["--speedup", f"{speedup:g}"]
    n, m = len(ts.defenders), len(ts.intruders)
    count_d = ["--count", str(n)] if n > 1 else []
    count_a = ["--count", str(m)] if m > 1 else []
    kinds = [p.vehicle for p in ts.intruders]
    d_static = [*sim_args("quad", autopilot, 0, 1, [*clock, *extra_args, *defender_args]), *count_d]
    a_static = [*sim_args(kinds[0], autopilot, n, n + 1, [*clock, *extra_args]), *count_a]
    if len(set(kinds)) > 1:  # quads and rovers among the intruders: one --vehicle each, in order
        a_static = _with_kinds(a_static, [a for k in kinds for a in ("--vehicle", k)])
    d_starts = [VehicleStart(home_arg(homes[p.name]), seed) for p in ts.defenders]
    a_starts = [VehicleStart(home_arg(homes[p.name]), seed) for p in ts.intruders]
    return [(d_static, d_starts), (a_static, a_starts)]


def _with_kinds(static: list[str], kind_args: list[str]) -> list[str]:
    """A command line with its single ``--vehicle K`` replaced by one per vehicle."""
    i = static.index("--vehicle")
    return [*static[:i], *kind_args, *static[i + 2 :]]


def run_team_sim_game(
    ts: TeamScenario,
    *,
    lockstep: bool = True,
    speedup: float = 1.0,
    autopilot: str = "ardupilot",
    team_recorder: TeamRecorderProtocol | None = None,
    log: Callable[[str], None] = print,
    warn: Callable[[str], None] | None = None,
    extra_sim_args: Sequence[str] = (),
    defender_args: Sequence[str] = (),
    seed: int = 0,
    pool: SimPool | None = None,
    tlog: str | Path | None = None,
    gcs: str | None = None,
    on_vehicle_lost: str | None = None,
    on_abort: AbortAction = "hold",
) -> TeamResult:
    """Play a team scenario on perimeter-sim (module docstring): fresh processes, or a ``pool``'s, reset."""
    processes = team_sim_processes(
        ts,
        lockstep=lockstep,
        speedup=speedup,
        autopilot=autopilot,
        seed=seed,
        extra_args=extra_sim_args,
        defender_args=defender_args,
    )

    def play(procs: list[SimProcess]) -> TeamResult:
        urls = [u for proc in procs for u in proc.urls]
        how = "lockstep" if lockstep else f"x{speedup:g}"
        log(f"vehicles up: {len(urls)} on {len(procs)} perimeter-sim processes ({how})")
        result = play_team_on_links(
            ts,
            {p.name: url for p, url in zip(ts.players, urls, strict=True)},
            lockstep=lockstep,
            team_recorder=team_recorder,
            log=log,
            warn=warn,
            tlog=tlog,
            gcs=gcs,
            on_vehicle_lost=on_vehicle_lost,
            on_abort=on_abort,
        )
        return _with(result, {"autopilot": autopilot, "vehicles": [proc.ready_line for proc in procs]})

    if pool is not None and lockstep:
        return pool.play_group(processes, play)
    procs = start_sims(
        [
            (name, [*static, *start_args(starts)])
            for name, (static, starts) in zip(("defenders", "intruders"), processes, strict=True)
        ]
    )
    try:
        return play(procs)
    finally:
        for proc in reversed(procs):
            proc.stop()


def run_team_sitl_game(
    ts: TeamScenario,
    *,
    autopilot: str,
    sitl_dir: str | Path,
    speedup: float = 1.0,
    team_recorder: TeamRecorderProtocol | None = None,
    log: Callable[[str], None] = print,
    warn: Callable[[str], None] | None = None,
    tlog: str | Path | None = None,
    gcs: str | None = None,
    on_vehicle_lost: str | None = None,
    on_abort: AbortAction = "hold",
) -> TeamResult:
    """Play a team scenario on real SITL, one instance per player, in realtime at ``speedup``.

    ArduPilot: Copter defenders and Rover intruders (``-I N`` instances, system ids 1..N+M); PX4: SIH quads
    and ackermann rovers. Every instance is always stopped afterwards, Ctrl-C included.
    """
    from perimeter_mav.runner.sitl import (
        ArduPilotBuild,
        PX4Build,
        free_instance,
        free_px4_instance,
        start_ardupilot,
        start_px4,
    )

    homes = team_homes(ts)
    procs: list[SitlProcess] = []
    urls: dict[str, str] = {}
    try:
        n = -1
        for sysid, p in enumerate(ts.players, start=1):
            air = p.role == "defender" or p.vehicle == "quad"
            kind: Literal["copter", "rover"] = "copter" if air else "rover"
            if autopilot == "ardupilot":
                n = free_instance(n + 1)
                proc = start_ardupilot(
                    p.name, ArduPilotBuild.find(sitl_dir), vehicle=kind, instance=n, home=home_arg(homes[p.name]),
                    speedup=speedup, sysid=sysid,
                )  # fmt: skip
            else:
                n = free_px4_instance(n + 1)
                model: Literal["quad", "rover"] = "quad" if air else "rover"
                proc = start_px4(
                    p.name,
                    PX4Build.find(sitl_dir),
                    model=model,
                    instance=n,
                    home=homes[p.name],
                    speedup=speedup,
                )
            procs.append(proc)
            urls[p.name] = proc.url
        log(f"vehicles up: {len(procs)} {autopilot} SITL instances; waiting for them to boot")
        result = play_team_on_links(
            ts, urls, lockstep=False, team_recorder=team_recorder, log=log, warn=warn, tlog=tlog, gcs=gcs,
            on_vehicle_lost=on_vehicle_lost, on_abort=on_abort,
        )  # fmt: skip
        return _with(
            result,
            {"autopilot": f"{autopilot} SITL", "vehicles": [p.ready_line for p in procs]},
        )
    finally:
        for proc in reversed(procs):
            with contextlib.suppress(Exception):
                proc.stop()


__all__ = [
    "play_team_on_links",
    "run_team_sim_game",
    "run_team_sitl_game",
    "team_homes",
    "team_sim_processes",
]
