"""``perimeter-mav``: the command line.

Every user error is one line on stderr and exit code 2; no tracebacks.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NoReturn

from perimeter_mav.game.errors import GameInputError
from perimeter_mav.link.endpoint import EndpointError, parse_endpoint
from perimeter_mav.link.tlog import TlogError
from perimeter_mav.records import GameResult, TeamResult
from perimeter_mav.runner.processes import SimStartError
from perimeter_mav.scenario import Scenario, ScenarioError
from perimeter_mav.team_scenario import TeamScenario
from perimeter_mav.telemetry.base import Recorder, TeamRecorderProtocol

if TYPE_CHECKING:
    from perimeter_mav.runner.firmware import PhysicsOptions, Stack


class CliError(Exception):
    """A user error the CLI reports as one line (exit 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise CliError(f"{self.prog}: {message} (see {self.prog} --help)")


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _cmd_solve(args: argparse.Namespace) -> int:
    from perimeter_mav.game.breaching import solve

    sol = solve(args.psi, args.phi, args.r, args.R, args.nu, v_D=args.vd)
    if args.json:
        print(
            json.dumps(
                {
                    "theta": sol.theta_rad,
                    "beta": sol.beta_rad,
                    "tau_defender": sol.tau_defender_s,
                    "tau_intruder": sol.tau_intruder_s,
                    "payoff": sol.payoff_s,
                    "dispersal": sol.dispersal,
                    "winner": "intruder" if sol.payoff_s > 0 else "defender",
                    "input": {
                        "psi": args.psi,
                        "phi": args.phi,
                        "r": args.r,
                        "R": args.R,
                        "nu": args.nu,
                        "vd": args.vd,
                    },
                }
            )
        )
    else:
        first = "intruder" if sol.payoff_s > 0 else "defender"
        print(f"optimal breaching angle theta* = {sol.theta_rad:.9f} rad (from the defender's azimuth)")
        print(f"optimal approach angle  beta*  = {sol.beta_rad:.9f} rad")
        print(f"defender target time tau_D = {sol.tau_defender_s:.6f} s (v_D = {args.vd} m/s)")
        print(f"intruder target time tau_A = {sol.tau_intruder_s:.6f} s (v_A = {args.nu * args.vd} m/s)")
        print(f"payoff p = tau_D - tau_A = {sol.payoff_s:.6f} s: the {first} reaches B first")
        if sol.dispersal:
            print("dispersal surface: -theta* is an equally good breaching point")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    """``perimeter-mav bench NAME``: every benchmark lives in ``mission.bench`` (see its docstring)."""
    import importlib

    if "--json" in args.extra:
        args.extra.remove("--json")
        args.json = True
    if args.what in _BENCH_WITH_OPTIONS:  # their own options follow the name
        module = importlib.import_module(f"mission.bench.{args.what.replace('-', '_')}")
        return int(module.main([*args.extra, *(["--json"] if args.json else [])]))
    if args.extra:
        raise CliError(f"perimeter-mav bench {args.what}: unexpected arguments {' '.join(args.extra)}")
    module = importlib.import_module(f"mission.bench.{_BENCH_MODULES[args.what]}")
    result = module.run()
    if args.json:
        print(json.dumps(result))
        return 0
    if args.what == "solver":
        print(f"scalar solve: {result['scalar_solve_us']:.2f} us median per configuration")
        print(
            f"vectorised solve: {result['vector_solve_ns']:.1f} ns per configuration "
            f"(median of 5 runs over {int(result['vector_configs'])} random configurations)"
        )
    elif args.what == "loop":
        print(
            f"decision latency: median {result['decision_latency_us_median']:.0f} us, "
            f"p99 {result['decision_latency_us_p99']:.0f} us (newer state in -> setpoints out)"
        )
        print(f"game in lockstep: {result['game_realtime_factor']:.1f}x real time (median of 3 demo games)")
        if "host_steal_pct" in result:
            print(
                f"machine meanwhile: {result['cpu_busy_pct']:.0f} % busy, {result['host_steal_pct']:.1f} % "
                "stolen by the hypervisor (figures of a contended host are not the code's)"
            )
    else:
        for key, value in result.items():
            print(f"{key}: {value:.4g}" if isinstance(value, float) else f"{key}: {value}")
    return 0


#: benchmarks that take their own options after the name (each module's ``main(argv)``)
_BENCH_WITH_OPTIONS = ("soak", "faults", "experiment", "team-loop", "firmware")

_BENCH_MODULES = {
    "solver": "solver",
    "team": "team",
    "physics": "physics",
    "sim": "vehicle",
    "loop": "loop",
    "recorder": "recorder",
}


def _summary_lines(result: GameResult) -> list[str]:
    fo = result.first_order
    lines = []
    if result.winner:
        fo_t = 0.0 if fo.t_final_s is None else fo.t_final_s
        lines.append(
            f"{result.winner} wins by {result.terminal_event} at t = {result.t_final_s:.2f} s "
            f"(first-order theory: {fo.winner} by {fo.terminal_event} at t = {fo_t:.2f} s)"
        )
    for key in ("l_d_over_R", "l_s_over_R"):
        mine, theory = getattr(result, key), getattr(fo, key)
        if mine is not None or theory is not None:
            m = "n/a" if mine is None else f"{mine:.4f}"
            th = "n/a" if theory is None else f"{theory:.4f}"
            lines.append(f"{key.replace('_over_R', ' / R')}: {m} (first-order: {th})")
    loop = result.loop
    if result.replay is not None:
        rp = result.replay
        lines.append(
            f"replayed from {rp['tlog']}: {loop.ticks} ticks, defender system {rp['defender_sysid']}, "
            f"intruder system {rp['intruder_sysid']}, clocks paired by {rp['clock_offset_from']}"
        )
    elif loop.ticks and loop.decision_latency_us_median is not None:
        lines.append(
            f"loop: {loop.ticks} ticks, decision latency median {loop.decision_latency_us_median:.0f} us, "
            f"p99 {loop.decision_latency_us_p99:.0f} us, {loop.realtime_factor:.1f}x real time"
        )
    return lines


def _log(args: argparse.Namespace) -> Callable[[str], None]:
    """The event log on stdout (nothing with --quiet)."""
    return (lambda _m: None) if args.quiet else (lambda m: print(m, flush=True))


def _warn(args: argparse.Namespace) -> Callable[[str], None]:
    """Warnings and errors: in the log, or on stderr with --quiet (they are never silenced)."""
    if args.quiet:
        return lambda m: print(m, file=sys.stderr, flush=True)
    return lambda m: print(m, flush=True)


def _clock_args(args: argparse.Namespace) -> tuple[bool, float]:
    if args.lockstep:
        return True, 1.0
    if args.speedup is not None:
        if not args.speedup > 0:
            raise CliError(f"perimeter-mav {args.command}: --speedup {args.speedup} must be > 0")
        return False, args.speedup
    return True, 1.0


def _finish(args: argparse.Namespace, result: GameResult) -> int:
    from perimeter_mav.runner.demo import write_result

    if args.json:
        write_result(args.json, result)
    if result.error:
        print(
            f"perimeter-mav {args.command}: game not finished ({result.terminal_event}): {result.error}",
            file=sys.stderr,
        )
    for line in _summary_lines(result):
        print(line)
    if result.tlog is not None:
        t = result.tlog
        if t.get("error"):
            print(f"perimeter-mav {args.command}: {t['error']}", file=sys.stderr)
        print(
            f"telemetry log written to {t['path']} ({t['frames']} frames; replay it with: perimeter-mav replay)"
        )
    if result.gcs is not None:
        g = result.gcs
        print(
            f"ground station {g['endpoint']}: {g['to_gcs']} frames mirrored, {g['from_gcs']} received, "
            f"routed {g['routed'] or 'none'}, not forwarded {g['dropped'] or 'none'}"
        )
    if args.json:
        print(f"result written to {args.json}")
    return 0 if result.winner else 1


def _check_gcs(args: argparse.Namespace) -> None:
    """A bad ``--gcs`` URL is one line and exit 2, before any vehicle is started."""
    if args.gcs is not None:
        parse_endpoint(args.gcs)


def _recorder(args: argparse.Namespace, scenario: Scenario) -> Recorder:
    """The recorder the flags ask for (a null recorder without --rrd / --rerun)."""
    from perimeter_mav.telemetry import RecorderError, make_recorder

    try:
        return make_recorder(
            rrd_path=args.rrd,
            rerun=args.rerun,
            rerun_url=args.rerun_url,
            nu=scenario.nu,
            defender_speed_mps=scenario.defender_speed_mps,
        )
    except RecorderError as exc:
        raise CliError(f"perimeter-mav {args.command}: {exc}") from None


def _recorded(rec: object, play: object) -> GameResult:
    """Run ``play(recorder)``, hand the result to the recorder, always close it."""
    from perimeter_mav.telemetry import record_result

    try:
        result = play(rec)  # type: ignore[operator]
        record_result(rec, result)  # type: ignore[arg-type]
        return result  # type: ignore[no-any-return]
    finally:
        rec.close()  # type: ignore[attr-defined]


def _cmd_view(args: argparse.Namespace) -> int:
    from perimeter_mav.telemetry import view_main

    return view_main(args.path, args.web)


def _cmd_demo(args: argparse.Namespace) -> int:
    from importlib.resources import files

    from perimeter_mav.runner.demo import run_sim_game
    from perimeter_mav.scenario import load_scenario

    ts = _demo_team_scenario(args)
    if ts is not None and not ts.one_vs_one:
        return _demo_team(args, ts)
    scenario = ts.base if ts is not None else load_scenario(str(files("mission") / "demo.toml"))
    if args.sitl:
        return _demo_sitl(args, scenario)
    _physics_options(args, "demo")  # (refuses --physics perimeter-sim and its options without --sitl)
    lockstep, speedup = _clock_args(args)
    _check_gcs(args)
    print(f"{scenario.name}: defender quadrotor vs ground intruder on two perimeter-sim processes")
    rec = _recorder(args, scenario)
    result = _recorded(
        rec,
        lambda r: run_sim_game(
            scenario,
            lockstep=lockstep,
            speedup=speedup,
            autopilot=args.autopilot,
            recorder=r,
            log=_log(args),
            warn=_warn(args),
            defender_args=(f"--fdm={args.fdm}",),
            extra_sim_args=(f"--wind={args.wind}",) if args.wind else (),
            tlog=args.tlog,
            gcs=args.gcs,
            on_abort=args.on_abort,
        ),
    )
    if args.rrd:
        print(f"recording written to {args.rrd} (open it with: perimeter-mav view {args.rrd})")
    return _finish(args, result)


def _demo_team_scenario(args: argparse.Namespace) -> TeamScenario | None:
    """The scenario ``demo --team NvM [--seed S]`` or ``demo --scenario FILE`` asks for (None: the demo's own)."""
    from importlib.resources import files

    from perimeter_mav.scenario import read_toml
    from perimeter_mav.team_scenario import load_team_scenario, team_from_mapping

    if args.team is not None and args.scenario is not None:
        raise CliError(
            "perimeter-mav demo: --team and --scenario exclude each other (a team file sets its players)"
        )
    if args.seed is not None and args.team is None and args.physics != "perimeter-sim":
        raise CliError(
            "perimeter-mav demo: --seed draws a --team configuration (give --team NvM) or seeds "
            "--physics perimeter-sim"
        )
    if args.scenario is not None:
        return load_team_scenario(args.scenario)
    if args.team is None:
        return None
    m = re.fullmatch(r"(\d+)v(\d+)", args.team)
    if m is None or not (1 <= int(m[1]) <= 50 and 1 <= int(m[2]) <= 50):
        raise CliError(
            f"perimeter-mav demo: --team {args.team!r}: accepted NvM, e.g. 3v3, with 1 <= N, M <= 50"
        )
    data = read_toml(str(files("mission") / "teams.toml"))
    data["name"] = f"demo: {m[1]} v {m[2]} on R = {data.get('game', {}).get('R_m', 10.0):g} m"
    data["teams"] = {**data.get("teams", {}), "defenders": int(m[1]), "intruders": int(m[2])}
    if args.seed is not None:
        data["teams"]["seed"] = args.seed
    return team_from_mapping(data, source=f"--team {args.team}")


def _team_recorder(args: argparse.Namespace) -> TeamRecorderProtocol:
    from perimeter_mav.telemetry import RecorderError, make_team_recorder

    try:
        return make_team_recorder(rrd_path=args.rrd, rerun=args.rerun, rerun_url=args.rerun_url)
    except RecorderError as exc:
        raise CliError(f"perimeter-mav {args.command}: {exc}") from None


def _demo_team(args: argparse.Namespace, ts: TeamScenario) -> int:
    """``demo --team NvM`` / ``demo --scenario TEAM.toml``: a team game on perimeter-sim or real SITL."""
    from perimeter_mav.runner.team_games import run_team_sim_game, run_team_sitl_game

    if args.physics != "sitl" or args.observe is not None or args.sensor_noise is not None:
        raise CliError(
            "perimeter-mav demo: --physics perimeter-sim and its options fly one-vs-one games "
            "(a team game on real SITL runs on the stack's own physics)"
        )
    _check_gcs(args)
    n, m = len(ts.defenders), len(ts.intruders)
    rec = _team_recorder(args)
    try:
        if args.sitl:
            sitl_dir, speedup, _ = _sitl_args(args)  # (--physics refused above)
            print(f"{ts.name}: {n} v {m} on {args.sitl} SITL from {sitl_dir}, x{speedup:g}")
            result = run_team_sitl_game(
                ts, autopilot=args.sitl, sitl_dir=sitl_dir, speedup=speedup, team_recorder=rec,
                log=_log(args), warn=_warn(args), tlog=args.tlog, gcs=args.gcs, on_abort=args.on_abort,
            )  # fmt: skip
        else:
            lockstep, speedup = _clock_args(args)
            print(f"{ts.name}: {n} defender(s) against {m} intruder(s) on two perimeter-sim processes")
            result = run_team_sim_game(
                ts, lockstep=lockstep, speedup=speedup, autopilot=args.autopilot, team_recorder=rec,
                log=_log(args), warn=_warn(args), defender_args=(f"--fdm={args.fdm}",),
                extra_sim_args=(f"--wind={args.wind}",) if args.wind else (), tlog=args.tlog, gcs=args.gcs,
                on_abort=args.on_abort,
            )  # fmt: skip
    finally:
        rec.close()
    if args.rrd:
        print(f"recording written to {args.rrd} (open it with: perimeter-mav view {args.rrd})")
    return _finish_team(args, result)


def _finish_team(args: argparse.Namespace, result: TeamResult) -> int:
    """Write and print a team result; exit 0 when the game reached its own end."""
    from perimeter_mav.runner.demo import write_json

    if args.json:
        write_json(args.json, result.to_json())
    if result.error:
        print(
            f"perimeter-mav {args.command}: game not finished ({result.terminal_event}): {result.error}",
            file=sys.stderr,
        )
    name = result.scenario.get("base", {}).get("name", "game")
    lines = _team_lines(name, result)
    lines[0] = lines[0].replace("(first-order team game)", "(on vehicles)")
    fo = result.first_order
    if fo is not None:
        lines.insert(
            2,
            f"first-order team game: captured {fo.captures}, breached {fo.breaches} at t = {fo.t_final_s:.2f} s",
        )
    loop = result.loop
    if loop is not None and loop.ticks and loop.decision_latency_us_median is not None:
        lines.append(
            f"loop: {loop.ticks} ticks, decision latency median {loop.decision_latency_us_median:.0f} us, "
            f"p99 {loop.decision_latency_us_p99:.0f} us, {loop.realtime_factor:.1f}x real time"
        )
    if result.closest_defenders_m is not None:
        lines.append(f"closest two defenders came: {result.closest_defenders_m:.2f} m")
    rp = result.where.get("replay")
    if rp is not None:
        ids = ", ".join(f"{name} {sysid}" for name, sysid in rp["sysids"].items())
        clocks = sorted(set(list(rp["clock_offset_from"].values())[1:])) or ["one vehicle"]
        lines.append(
            f"replayed from {rp['tlog']}: {loop.ticks if loop else 0} ticks, systems {ids}, "
            f"clocks paired by {'; '.join(clocks)}"
        )
    for line in lines:
        print(line)
    tlog = result.where.get("tlog")
    if tlog is not None:
        print(f"telemetry log written to {tlog['path']} ({tlog['frames']} frames)")
    if args.json:
        print(f"result written to {args.json}")
    return 0 if result.error is None else 1


def _sitl_args(args: argparse.Namespace) -> tuple[str, float, PhysicsOptions | None]:
    """``--sitl-dir`` (or its environment variable), ``--speedup`` and ``--physics`` of a game on real SITL."""
    import os

    physics = _physics_options(args, args.command)  # its options' errors first
    if args.lockstep and physics is None:
        raise CliError(
            f"perimeter-mav {args.command}: --lockstep is perimeter-sim's; real SITL runs in realtime "
            "(--speedup X), or in lockstep on perimeter-sim's physics (--physics perimeter-sim)"
        )
    env = "PMAV_ARDUPILOT_SITL" if args.sitl == "ardupilot" else "PMAV_PX4_SITL"
    sitl_dir = args.sitl_dir or os.environ.get(env)
    if not sitl_dir:
        raise CliError(
            f"perimeter-mav {args.command}: --sitl {args.sitl} needs --sitl-dir PATH (the source tree you built) or {env}"
        )
    speedup = 1.0 if args.speedup is None else args.speedup
    if not speedup > 0:
        raise CliError(f"perimeter-mav {args.command}: --speedup {speedup} must be > 0")
    return sitl_dir, speedup, physics


def _demo_sitl(args: argparse.Namespace, scenario: Scenario) -> int:
    """``demo --sitl ardupilot|px4 --sitl-dir PATH [--physics perimeter-sim]``: the demo on real SITL binaries."""
    from perimeter_mav.runner.demo import run_sitl_game

    sitl_dir, speedup, physics = _sitl_args(args)
    airframes = None
    if physics is not None:
        from mission.firmware import firmware_airframes

        airframes = firmware_airframes()
        what = "ArduCopter + Rover" if args.sitl == "ardupilot" else "PX4 quad + differential rover"
        how = f"on perimeter-sim's physics ({physics.fdm}, lockstep, states from the {physics.observe})"
    else:
        what = "ArduCopter + Rover" if args.sitl == "ardupilot" else "PX4 SIH quad + ackermann rover"
        how = f"x{speedup:g}"
    _check_gcs(args)
    print(f"{scenario.name}: {what} SITL from {sitl_dir}, {how}")
    rec = _recorder(args, scenario)
    result = _recorded(
        rec,
        lambda r: run_sitl_game(
            scenario,
            autopilot=args.sitl,
            sitl_dir=sitl_dir,
            speedup=speedup,
            recorder=r,
            log=_log(args),
            warn=_warn(args),
            tlog=args.tlog,
            gcs=args.gcs,
            physics=physics,
            airframes=airframes,
            on_abort=args.on_abort,
        ),
    )
    if args.rrd:
        print(f"recording written to {args.rrd} (open it with: perimeter-mav view {args.rrd})")
    return _finish(args, result)


def _play_urls(args: argparse.Namespace, ts: TeamScenario, command: str = "play") -> dict[str, str]:
    """Every player's vehicle URL from ``--vehicle NAME=URL`` (and ``--defender`` / ``--intruder``)."""
    urls: dict[str, str] = {}
    names = [p.name for p in ts.players]
    for item in args.vehicle or []:
        name, eq, url = item.partition("=")
        if not eq or not url:
            raise CliError(
                f"perimeter-mav {command}: --vehicle {item!r}: accepted NAME=URL, e.g. d1=udpout:127.0.0.1:14560"
            )
        if name not in names:
            raise CliError(
                f"perimeter-mav {command}: --vehicle {item!r}: no player {name!r}; the scenario's: {', '.join(names)}"
            )
        if name in urls:
            raise CliError(f"perimeter-mav {command}: --vehicle {name}= given twice")
        parse_endpoint(url)
        urls[name] = url
    for role, url in (("defender", args.defender), ("intruder", args.intruder)):
        if url is not None:
            if role not in names:
                raise CliError(
                    f"perimeter-mav {command}: --{role} is for one-vs-one scenarios; give --vehicle NAME=URL for each player"
                )
            urls.setdefault(role, url)
    missing = [n for n in names if n not in urls]
    if missing:
        how = "--defender / --intruder URL" if ts.one_vs_one else "--vehicle NAME=URL for each player"
        raise CliError(f"perimeter-mav {command}: no vehicle for {', '.join(missing)}: give {how}")
    return urls


def _cmd_play(args: argparse.Namespace) -> int:
    from perimeter_mav.runner.demo import play_on_links
    from perimeter_mav.team_scenario import load_team_scenario

    ts = load_team_scenario(args.scenario)
    urls = _play_urls(args, ts)
    if not ts.one_vs_one:
        return _play_team(args, ts, urls)
    scenario = ts.base
    args.defender, args.intruder = urls["defender"], urls["intruder"]
    center = _parse_center(args.center, "play")
    if args.dry_run:
        from perimeter_mav.runner.outcome import first_order_reference

        print(f"dry run of {scenario.name} (nothing armed, no vehicle contacted):")
        print(
            f"  defender {args.defender}, strategy {scenario.defender_strategy}, {scenario.defender_speed_mps} m/s"
        )
        print(
            f"  intruder {args.intruder}, strategy {scenario.intruder_strategy}, {scenario.intruder_speed_mps} m/s"
        )
        print(
            f"  centre {center or scenario.center}, R = {scenario.R_m} m, fence radius {scenario.fence_radius} m, "
            f"altitude {scenario.fence_altitude} m"
        )
        fo = first_order_reference(scenario)
        print(
            f"  first-order prediction: {fo.winner} by {fo.terminal_event} at t = {fo.t_final_s:.2f} s, "
            f"l_d / R = {fo.l_d_over_R}, l_s / R = {fo.l_s_over_R}"
        )
        return 0
    _check_gcs(args)
    rec = _recorder(args, scenario)
    result = _recorded(
        rec,
        lambda r: play_on_links(
            scenario,
            args.defender,
            args.intruder,
            lockstep=args.lockstep,
            center=center,
            signing_key=args.signing_key,
            recorder=r,
            log=_log(args),
            warn=_warn(args),
            tlog=args.tlog,
            gcs=args.gcs,
            preflight=not args.skip_preflight,
            on_abort=args.on_abort,
        ),
    )
    if args.rrd:
        print(f"recording written to {args.rrd}")
    return _finish(args, result)


def _play_team(args: argparse.Namespace, ts: TeamScenario, urls: dict[str, str]) -> int:
    """``play TEAM.toml --vehicle NAME=URL ...``: a team game on running vehicles."""
    from perimeter_mav.runner.team_games import play_team_on_links

    center = _parse_center(args.center, "play")
    if args.dry_run:
        from perimeter_mav.team_play import first_order_team_result

        print(f"dry run of {ts.name} (nothing armed, no vehicle contacted):")
        for p in ts.players:
            print(
                f"  {p.role} {p.name}: {urls[p.name]}, strategy {p.strategy}, {p.speed_mps} m/s, start {list(p.start_g_m)}"
            )
        fo = first_order_team_result(ts)
        print(
            f"  first-order prediction: captured {fo.captures}, breached {fo.breaches}, guaranteed {fo.guaranteed_captures}"
        )
        return 0
    _check_gcs(args)
    rec = _team_recorder(args)
    try:
        result = play_team_on_links(
            ts, urls, lockstep=args.lockstep, team_recorder=rec, log=_log(args), warn=_warn(args), center=center,
            signing_key=args.signing_key, tlog=args.tlog, gcs=args.gcs, preflight=not args.skip_preflight,
            on_abort=args.on_abort,
        )  # fmt: skip
    finally:
        rec.close()
    return _finish_team(args, result)


def _cmd_preflight(args: argparse.Namespace) -> int:
    """``perimeter-mav preflight SCENARIO.toml --defender URL --intruder URL``: every check, nothing armed."""
    from perimeter_mav.runner.demo import write_json
    from perimeter_mav.runner.preflight import preflight_on_links
    from perimeter_mav.team_scenario import load_team_scenario

    ts = load_team_scenario(args.scenario)
    urls = _play_urls(args, ts, "preflight")
    center = _parse_center(args.center, "preflight")
    report = preflight_on_links(
        ts, urls, center=center, lockstep=args.lockstep, signing_key=args.signing_key,
        log=_log(args), warn=_warn(args),
    )  # fmt: skip
    for line in report.lines():
        print(line)
    if args.json:
        doc = {"scenario": ts.name, "vehicles": urls, **report.to_json()}
        try:
            write_json(args.json, doc)
        except OSError as exc:
            raise CliError(
                f"perimeter-mav preflight: --json {args.json}: cannot write ({exc.strerror or exc})"
            ) from None
        print(f"report written to {args.json}")
    return 0 if report.ok else 1


def _identify_vehicle(args: argparse.Namespace) -> tuple[str, bool, list[object], str]:
    """The vehicle to identify: ``(url, lockstep, processes to stop, what it is)``; starts one if asked."""
    import os

    given = [x for x in (args.vehicle, args.sim, args.sitl) if x]
    if len(given) != 1:
        raise CliError("perimeter-mav identify: give exactly one of --vehicle URL, --sim FDM, --sitl STACK")
    if not args.sitl:
        _physics_options(args, "identify")  # (refuses --physics perimeter-sim and its options without --sitl)
    if args.vehicle:
        if args.speedup is not None:
            raise CliError("perimeter-mav identify: --speedup applies to --sim / --sitl (vehicles it starts)")
        return args.vehicle, args.lockstep, [], args.vehicle
    if args.speedup is not None and not args.speedup > 0:
        raise CliError(f"perimeter-mav identify: --speedup {args.speedup} must be > 0")
    if args.sim:
        from perimeter_mav.runner.processes import start_sim

        lockstep = args.speedup is None
        clock = ["--lockstep"] if lockstep else ["--speedup", f"{args.speedup:g}"]
        proc = start_sim(
            "vehicle", ["--vehicle", "quad", "--autopilot", args.autopilot, "--fdm", args.sim, *clock]
        )
        what = f"perimeter-sim quad ({args.autopilot}, {args.sim}, {'lockstep' if lockstep else f'x{args.speedup:g}'})"
        return proc.url, lockstep, [proc], what
    physics = _physics_options(args, "identify")
    if args.lockstep and physics is None:
        raise CliError(
            "perimeter-mav identify: --lockstep is perimeter-sim's; real SITL runs in realtime, or in lockstep "
            "on perimeter-sim's physics (--physics perimeter-sim)"
        )
    from perimeter_mav.runner.sitl import ArduPilotBuild, PX4Build, free_instance, start_ardupilot, start_px4

    env = "PMAV_ARDUPILOT_SITL" if args.sitl == "ardupilot" else "PMAV_PX4_SITL"
    sitl_dir = args.sitl_dir or os.environ.get(env)
    if not sitl_dir:
        raise CliError(f"perimeter-mav identify: --sitl {args.sitl} needs --sitl-dir PATH or {env}")
    speedup = 1.0 if args.speedup is None else args.speedup
    home = (-35.363261, 149.165230, 584.0)
    if physics is not None:
        from mission.firmware import firmware_airframes
        from perimeter_mav.runner.firmware import VehicleSpec, start_firmware_vehicles

        spec = VehicleSpec("vehicle", "quad", home, sysid=1)
        stack: Stack = "ardupilot" if args.sitl == "ardupilot" else "px4"
        (vehicle,) = start_firmware_vehicles(
            stack, sitl_dir, [spec], airframes=firmware_airframes(), options=physics
        )
        what = f"{'ArduCopter' if stack == 'ardupilot' else 'PX4'} SITL on perimeter-sim's physics ({physics.fdm}, lockstep; {sitl_dir})"
        return vehicle.url, True, [vehicle], what
    if args.sitl == "ardupilot":
        build = ArduPilotBuild.find(sitl_dir)
        home_txt = f"{home[0]:.9f},{home[1]:.9f},{home[2]:.3f},0"
        sproc = start_ardupilot(
            "vehicle",
            build,
            vehicle="copter",
            instance=free_instance(),
            home=home_txt,
            speedup=speedup,
            sysid=1,
        )
        what = f"ArduCopter SITL x{speedup:g} ({sitl_dir})"
    else:
        sproc = start_px4(
            "vehicle", PX4Build.find(sitl_dir), model="quad", instance=0, home=home, speedup=speedup
        )
        what = f"PX4 SIH quad x{speedup:g} ({sitl_dir})"
    return sproc.url, False, [sproc], what


def _cmd_identify(args: argparse.Namespace) -> int:
    from perimeter_mav.identify import fit
    from perimeter_mav.link.errors import LinkError
    from perimeter_mav.runner.identify import IdentifyConfig, IdentifyError, identify_on, identify_report

    try:
        cfg = IdentifyConfig(
            speed_mps=args.speed, altitude_m=args.altitude, rate_hz=args.rate, climb=not args.no_climb,
            land=not args.no_land, settle_s=args.settle,
        )  # fmt: skip
    except ValueError as exc:
        raise CliError(f"perimeter-mav identify: {exc}") from None
    url, lockstep, procs, what = _identify_vehicle(args)
    print(f"identifying {what}: the game's loop at {cfg.rate_hz:g} Hz, {cfg.speed_mps:g} m/s")
    from perimeter_mav.runner.firmware import FirmwareVehicle

    firmware = next((p for p in procs if isinstance(p, FirmwareVehicle)), None)
    try:
        run = identify_on(
            url, cfg, lockstep=lockstep, log=_log(args), signing_key=args.signing_key, firmware=firmware
        )
    except (IdentifyError, LinkError) as exc:
        print(f"perimeter-mav identify: {exc}", file=sys.stderr)
        return 1
    finally:
        for proc in reversed(procs):
            proc.stop()  # type: ignore[attr-defined]
    result = fit(run.record)
    report = identify_report(run, result, cfg, url=url, source=what)
    for line in report["summary"]:
        print(line)
    if args.json:
        from perimeter_mav.runner.demo import write_json

        write_json(args.json, report)
        print(f"written to {args.json}")
    return 0


def _cmd_team(args: argparse.Namespace) -> int:
    """``perimeter-mav team SCENARIO.toml``: the first-order team game of any scenario file (docs/teams.md)."""
    from perimeter_mav.team_play import first_order_team_game, record_team_game, team_result
    from perimeter_mav.team_scenario import load_team_scenario
    from perimeter_mav.telemetry import NullTeamRecorder, RecorderError, make_team_recorder

    ts = load_team_scenario(args.scenario)
    if args.policy is not None:
        ts = ts.with_policy(args.policy)
    try:
        rec = make_team_recorder(rrd_path=args.rrd, rerun=args.rerun, rerun_url=args.rerun_url)
    except RecorderError as exc:
        raise CliError(f"perimeter-mav team: {exc}") from None
    try:
        game = first_order_team_game(ts, record=not isinstance(rec, NullTeamRecorder))
        result = team_result(ts, game)
        if game.trajectories is not None:
            record_team_game(rec, ts, game, result)
    finally:
        rec.close()
    if args.json:
        from perimeter_mav.runner.demo import write_json

        try:
            write_json(args.json, result.to_json())
        except (OSError, ValueError) as exc:
            why = getattr(exc, "strerror", None) or exc
            raise CliError(f"perimeter-mav team: --json {args.json}: cannot write ({why})") from None
    for line in _team_lines(ts.name, result):
        print(line)
    if args.rrd:
        print(f"recording written to {args.rrd} (open it with: perimeter-mav view {args.rrd})")
    if args.json:
        print(f"result written to {args.json}")
    return 0


def _team_lines(name: str, r: object) -> list[str]:
    """The summary of a team result: the score beside the guarantee, then one line per player."""
    from perimeter_mav.records import TeamResult

    assert isinstance(r, TeamResult)
    m = sum(p.role == "intruder" for p in r.players)
    n = len(r.players) - m
    lines = [
        f"{name}: {n} defender(s) against {m} intruder(s), policy {r.policy} (first-order team game)",
        f"captured {r.captures} of {m}, breached {r.breaches}"
        + (f", {r.timeouts} timed out" if r.timeouts else "")
        + f"; the matching guaranteed {r.guaranteed_captures} at t = 0; over at t = {r.t_final_s:.2f} s",
    ]
    if r.winner is not None or n == m == 1:
        metrics = ", ".join(
            f"{k.replace('_over_R', ' / R')} = {getattr(r, k):.4f}"
            for k in ("l_d_over_R", "l_s_over_R")
            if getattr(r, k) is not None
        )
        lines.append(
            f"one-vs-one: {r.winner or 'nobody'} wins by {r.terminal_event}"
            + (f" ({metrics})" if metrics else "")
        )
    for p in r.players:
        if p.role == "defender":
            lines.append(f"  {p.name:>10}  defender  captured {', '.join(p.captured) or 'none'}")
        else:
            how = f"{p.terminal_event} at t = {p.t_s:.2f} s" + (
                f" by {p.captured_by}" if p.captured_by else ""
            )
            tag = " [guaranteed]" if p.guaranteed else ""
            lines.append(f"  {p.name:>10}  intruder  {how}{tag}" + (f"; {p.note}" if p.note else ""))
    return lines


def _add_team_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    team = sub.add_parser(
        "team",
        help="the first-order team game of a scenario: N defenders against M intruders (docs/teams.md)",
        description="Play a team scenario ([[defenders]] / [[intruders]] tables or [teams]; any one-vs-one "
        "file is its 1 v 1 team) as point particles under perfect control, with its assignment policy.",
        allow_abbrev=False,
    )
    team.add_argument("scenario", metavar="SCENARIO.toml", help="the scenario (see docs/teams.md)")
    team.add_argument("--json", metavar="PATH", help="write the result JSON here")
    team.add_argument("--policy", metavar="NAME", help="the assignment policy instead of the scenario's")
    _rerun_flags(team)
    team.set_defaults(func=_cmd_team)


def _abort_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--on-abort",
        choices=["hold", "land", "rtl"],
        default="hold",
        help="what Ctrl-C / SIGTERM does to every vehicle (default hold); a second Ctrl-C within 3 s lands all",
    )


def _add_preflight_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    pre = sub.add_parser(
        "preflight",
        help="check every vehicle against the game before a flight (GPS, EKF, battery, home, fence, failsafes)",
        description="Connect to the vehicles of a scenario and check each against the game: GPS fix, satellites "
        "and HDOP, the EKF's flags, the battery for the game's duration, home, the fence around the hemisphere, "
        "the parameters the game will change, the failsafes, the autopilot's own pre-arm verdict. Nothing is "
        "armed or changed. Exit 1 on a failed check (docs/flight-test.md).",
        allow_abbrev=False,
    )
    pre.add_argument("scenario", metavar="SCENARIO.toml", help="the scenario (one-vs-one or team)")
    pre.add_argument("--defender", metavar="URL", help="the (first) defender's vehicle")
    pre.add_argument("--intruder", metavar="URL", help="the (first) intruder's vehicle")
    pre.add_argument(
        "--vehicle",
        metavar="NAME=URL",
        action="append",
        default=[],
        help="a team scenario's player's vehicle",
    )
    pre.add_argument("--center", metavar="LAT,LON,ALT_M", help="hemisphere centre (default: the scenario's)")
    pre.add_argument("--json", metavar="PATH", help="write the report here")
    pre.add_argument("--lockstep", action="store_true", help="perimeter-sim vehicles started with --lockstep")
    pre.add_argument("--signing-key", metavar="KEY", help="MAVLink 2 signing key")
    pre.add_argument("--quiet", action="store_true", help="only the checks")
    pre.set_defaults(func=_cmd_preflight)


def _link_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--tlog",
        metavar="PATH",
        help="write every MAVLink frame of both links, both directions, to a telemetry log (.tlog)",
    )
    p.add_argument(
        "--gcs",
        metavar="URL",
        help="mirror both vehicles to a ground station and route its commands back, e.g. udpout:127.0.0.1:14550",
    )


def _physics_flags(p: argparse.ArgumentParser, *, fdm_wind: bool, seed: bool = True) -> None:
    """``--physics``: real SITL on its stack's own physics (default) or on perimeter-sim's; and its options."""
    p.add_argument(
        "--physics",
        choices=["sitl", "perimeter-sim"],
        default="sitl",
        help="with --sitl: the stack's own simulator (realtime, default) or perimeter-sim's physics driven by "
        "the firmware's motor outputs (lockstep; docs/firmware-physics.md)",
    )
    if fdm_wind:
        p.add_argument(
            "--fdm",
            choices=["native", "jsbsim"],
            default="native",
            help="with --physics perimeter-sim: the quadrotor's flight dynamics",
        )
        p.add_argument(
            "--wind", metavar="SPEC", help="with --physics perimeter-sim: wind, e.g. 'steady=3,0,0'"
        )
    p.add_argument(
        "--observe",
        choices=["firmware", "truth"],
        default=None,
        help="with --physics perimeter-sim: states from the firmware's estimate (default ArduPilot) or the "
        "physics' ground truth (default PX4, whose telemetry timing is not repeatable)",
    )
    p.add_argument(
        "--sensor-noise",
        metavar="SPEC",
        help="with --physics perimeter-sim: sensor noise std, e.g. 'accel=0.02,gyro=0.002' (defaults: "
        "ArduPilot none, PX4 its minimum)",
    )
    if seed:
        p.add_argument("--seed", type=int, default=0, help="with --physics perimeter-sim: the physics' seed")


def _physics_options(args: argparse.Namespace, command: str) -> PhysicsOptions | None:
    """The perimeter-sim physics options of ``--physics perimeter-sim`` (None: the stack's own physics)."""
    from perimeter_mav.runner.firmware import Observe, PhysicsOptions

    if args.physics != "perimeter-sim":
        for flag in ("observe", "sensor_noise"):
            if getattr(args, flag, None) is not None:
                raise CliError(
                    f"perimeter-mav {command}: --{flag.replace('_', '-')} needs --physics perimeter-sim"
                )
        return None
    if not args.sitl:
        raise CliError(
            f"perimeter-mav {command}: --physics perimeter-sim needs --sitl ardupilot|px4 (the firmware)"
        )
    if getattr(args, "speedup", None) is not None:
        raise CliError(
            f"perimeter-mav {command}: --physics perimeter-sim runs in lockstep, as fast as the machine allows "
            "(no --speedup)"
        )
    if args.wind:
        from sim.wind import WindError, parse_wind

        try:
            parse_wind(args.wind)
        except WindError as exc:
            raise CliError(f"perimeter-mav {command}: --wind: {exc}") from None
    if args.sensor_noise:
        from sim.bridge.sensors import SensorNoise

        try:
            SensorNoise.parse(args.sensor_noise)
        except ValueError as exc:
            raise CliError(f"perimeter-mav {command}: --sensor-noise: {exc}") from None
    observe: Observe = args.observe or ("truth" if args.sitl == "px4" else "firmware")
    return PhysicsOptions(
        fdm=args.fdm,
        wind=args.wind,
        seed=0 if args.seed is None else args.seed,
        sensor_noise=args.sensor_noise,
        observe=observe,
    )


def _cmd_replay(args: argparse.Namespace) -> int:
    """``perimeter-mav replay FLIGHT.tlog --scenario S.toml``: the game a telemetry log holds."""
    from perimeter_mav.replay import ReplayError, replay_tlog
    from perimeter_mav.team_replay import parse_sysids
    from perimeter_mav.team_scenario import load_team_scenario

    ts = load_team_scenario(args.scenario)
    center = _parse_center(args.center, "replay")
    try:
        sysids = parse_sysids(args.sysid or [])
    except ReplayError as exc:
        raise CliError(f"perimeter-mav replay: {exc}") from None
    if not ts.one_vs_one:
        return _replay_team(args, ts, sysids, center)
    scenario = ts.base
    defender_sysid, intruder_sysid = _duel_sysids(args, sysids)
    rec = _recorder(args, scenario)
    try:
        result = _recorded(
            rec,
            lambda r: replay_tlog(
                args.tlog,
                scenario,
                defender_sysid=defender_sysid,
                intruder_sysid=intruder_sysid,
                center=center,
                start_s=args.start_s,
                recorder=r,
                log=_log(args),
            ),
        )
    except ReplayError as exc:
        raise CliError(f"perimeter-mav replay: {exc}") from None
    if args.rrd:
        print(f"recording written to {args.rrd} (open it with: perimeter-mav view {args.rrd})")
    return _finish(args, result)


def _duel_sysids(args: argparse.Namespace, sysids: dict[str, int]) -> tuple[int | None, int | None]:
    """A one-vs-one replay's two system ids: ``--defender-sysid`` / ``--intruder-sysid`` or ``--sysid``."""
    bad = [name for name in sysids if name not in ("defender", "intruder")]
    if bad:
        raise CliError(
            f"perimeter-mav replay: --sysid {bad[0]}=...: no player {bad[0]!r}; the scenario's: defender, intruder"
        )
    out = []
    for role, flag in (("defender", args.defender_sysid), ("intruder", args.intruder_sysid)):
        if flag is not None and role in sysids and sysids[role] != flag:
            raise CliError(
                f"perimeter-mav replay: --{role}-sysid {flag} and --sysid {role}={sysids[role]} differ"
            )
        out.append(flag if flag is not None else sysids.get(role))
    return out[0], out[1]


def _replay_team(
    args: argparse.Namespace,
    ts: TeamScenario,
    sysids: dict[str, int],
    center: tuple[float, float, float] | None,
) -> int:
    """``replay TEAM.tlog --scenario TEAM.toml [--sysid NAME=N ...]``: a team game from its telemetry log."""
    from perimeter_mav.replay import ReplayError
    from perimeter_mav.team_replay import replay_team_tlog

    for flag, given in (("--defender-sysid", args.defender_sysid), ("--intruder-sysid", args.intruder_sysid)):
        if given is not None:
            raise CliError(
                f"perimeter-mav replay: {flag} is for one-vs-one scenarios; give --sysid NAME=N for a team's players"
            )
    rec = _team_recorder(args)
    try:
        result = replay_team_tlog(
            args.tlog, ts, sysids=sysids, center=center, start_s=args.start_s, recorder=rec, log=_log(args)
        )
    except ReplayError as exc:
        raise CliError(f"perimeter-mav replay: {exc}") from None
    finally:
        rec.close()
    if args.rrd:
        print(f"recording written to {args.rrd} (open it with: perimeter-mav view {args.rrd})")
    return _finish_team(args, result)


def _parse_center(text: str | None, command: str) -> tuple[float, float, float] | None:
    if not text:
        return None
    try:
        parts = [float(v) for v in text.split(",")]
    except ValueError:
        parts = []
    if len(parts) != 3 or not all(math.isfinite(v) for v in parts):
        raise CliError(f"perimeter-mav {command}: --center {text!r} must be LAT,LON,ALT_M")
    return (parts[0], parts[1], parts[2])


def _rerun_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rrd", metavar="PATH", help="save a Rerun recording (.rrd)")
    p.add_argument(
        "--rerun",
        choices=["spawn", "connect", "serve"],
        help="live view: spawn the native viewer, connect to a running one, or serve the web viewer on 127.0.0.1",
    )
    p.add_argument("--rerun-url", metavar="URL", help="with --rerun connect: the viewer's gRPC URL")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests)."""
    parser = _Parser(prog="perimeter-mav", description=__doc__, allow_abbrev=False)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    solve = sub.add_parser(
        "solve",
        help="optimal breaching point, target times and payoff of one configuration",
        description="Optimal breaching point (theta*, beta*), target times and payoff (eqs. 1, 3, 4).",
        allow_abbrev=False,
    )
    solve.add_argument("--psi", type=_finite, required=True, help="relative azimuth psi_A - psi_D (rad)")
    solve.add_argument("--phi", type=_finite, required=True, help="defender elevation, [0, pi/2] (rad)")
    solve.add_argument("--r", type=_finite, required=True, help="intruder distance from the centre (m), > R")
    solve.add_argument("--R", type=_finite, required=True, help="hemisphere radius (m), > 0")
    solve.add_argument("--nu", type=_finite, required=True, help="speed ratio v_A / v_D, (0, 1]")
    solve.add_argument("--vd", type=_finite, default=1.0, help="defender speed (m/s), default 1")
    solve.add_argument("--json", action="store_true", help="print one JSON object")
    solve.set_defaults(func=_cmd_solve)

    demo = sub.add_parser(
        "demo",
        help="the main job: one game on two simulated vehicles (quadrotor defender, ground intruder)",
        description="Start two perimeter-sim processes on free loopback ports, play mission/demo.toml, stop them.",
        allow_abbrev=False,
    )
    demo.add_argument("--json", metavar="PATH", help="write the result JSON here")
    _rerun_flags(demo)
    _link_flags(demo)
    clock = demo.add_mutually_exclusive_group()
    clock.add_argument("--speedup", type=_finite, help="realtime simulation, sped up X times")
    clock.add_argument("--lockstep", action="store_true", help="deterministic lockstep (the default)")
    demo.add_argument(
        "--autopilot", choices=["ardupilot", "px4"], default="ardupilot", help="autopilot flavour"
    )
    demo.add_argument(
        "--fdm", choices=["native", "jsbsim"], default="native", help="the defender's flight dynamics"
    )
    demo.add_argument(
        "--wind", metavar="SPEC", help="wind for both vehicles, e.g. 'steady=3,0,0;turb=light;seed=7'"
    )
    demo.add_argument(
        "--sitl",
        choices=["ardupilot", "px4"],
        help="play on real SITL binaries instead (ArduCopter + Rover, or PX4 SIH quad + ackermann rover)",
    )
    demo.add_argument(
        "--sitl-dir",
        metavar="PATH",
        help="with --sitl: the built source tree (or PMAV_ARDUPILOT_SITL / PMAV_PX4_SITL)",
    )
    demo.add_argument(
        "--team", metavar="NvM", help="a team game: N defenders against M intruders, drawn (docs/teams.md)"
    )
    demo.add_argument(
        "--seed",
        type=int,
        metavar="S",
        help="with --team: the configuration's seed; with --physics perimeter-sim: the physics' seed",
    )
    demo.add_argument(
        "--scenario",
        metavar="FILE",
        help="any scenario file, one-vs-one or a team (default mission/demo.toml)",
    )
    _physics_flags(demo, fdm_wind=False, seed=False)
    demo.add_argument("--quiet", action="store_true", help="only the outcome")
    _abort_flag(demo)
    demo.set_defaults(func=_cmd_demo)

    _add_preflight_parser(sub)

    play = sub.add_parser(
        "play",
        help="play a scenario against vehicles that are already running (sim, SITL or hardware)",
        allow_abbrev=False,
    )
    play.add_argument("scenario", help="scenario TOML (see mission/demo.toml)")
    play.add_argument(
        "--defender", metavar="URL", help="one-vs-one: e.g. udpout:127.0.0.1:14560, tcp:127.0.0.1:5760"
    )
    play.add_argument("--intruder", metavar="URL", help="one-vs-one: e.g. udpin:127.0.0.1:14541")
    play.add_argument(
        "--vehicle",
        action="append",
        metavar="NAME=URL",
        help="the vehicle of the scenario's player NAME (one per player; a team scenario's way)",
    )
    play.add_argument("--center", metavar="LAT,LON,ALT_M", help="hemisphere centre (default: the scenario's)")
    play.add_argument("--json", metavar="PATH", help="write the result JSON here")
    _rerun_flags(play)
    _link_flags(play)
    play.add_argument(
        "--lockstep", action="store_true", help="drive perimeter-sim vehicles started with --lockstep"
    )
    play.add_argument(
        "--signing-key", metavar="KEY", help="MAVLink 2 signing key (64 hex chars or passphrase)"
    )
    play.add_argument("--dry-run", action="store_true", help="print the plan; arm nothing")
    play.add_argument(
        "--skip-preflight",
        action="store_true",
        help="arm without the preflight (docs/flight-test.md); logged as a warning",
    )
    _abort_flag(play)
    play.add_argument("--quiet", action="store_true", help="only the outcome")
    play.set_defaults(func=_cmd_play)

    ident = sub.add_parser(
        "identify",
        help="fit the defender's closed loop (commanded velocity -> velocity) from its own response",
        description="Fly a quadrotor through steps, ramps, a turn and climbs of velocity commands at the game's "
        "loop rate, in the setpoint form the runner uses for it, then hold and land; fit delay, lag, "
        "acceleration and jerk limits (docs/runner.md, 'Identifying a vehicle').",
        allow_abbrev=False,
    )
    ident.add_argument("--vehicle", metavar="URL", help="a running vehicle, e.g. udpout:127.0.0.1:14560")
    ident.add_argument(
        "--sim", choices=["native", "jsbsim"], help="start a perimeter-sim quadrotor with this FDM"
    )
    ident.add_argument(
        "--sitl", choices=["ardupilot", "px4"], help="start a real SITL copter (ArduCopter / PX4 SIH)"
    )
    ident.add_argument(
        "--sitl-dir", metavar="PATH", help="with --sitl: the build (or PMAV_ARDUPILOT_SITL / PMAV_PX4_SITL)"
    )
    _physics_flags(ident, fdm_wind=True)
    ident.add_argument(
        "--autopilot", choices=["ardupilot", "px4"], default="ardupilot", help="with --sim: flavour"
    )
    ident.add_argument(
        "--lockstep", action="store_true", help="--vehicle is a perimeter-sim started with --lockstep"
    )
    ident.add_argument("--speedup", type=_finite, help="with --sim / --sitl: realtime, sped up X times")
    ident.add_argument(
        "--speed", type=_finite, default=1.0, help="command speed (m/s), default 1 (the game's)"
    )
    ident.add_argument(
        "--altitude", type=_finite, default=8.0, help="hover altitude above takeoff (m), default 8"
    )
    ident.add_argument(
        "--rate", type=_finite, default=20.0, help="command rate (Hz), default 20 (the game's loop)"
    )
    ident.add_argument(
        "--settle",
        type=_finite,
        metavar="S",
        default=1.0,
        help="the hover must be still this long before the program (s), default 1; longer waits out a "
        "wandering hover (within 120 s of the climb)",
    )
    ident.add_argument("--no-climb", action="store_true", help="leave out the climbing / descending steps")
    ident.add_argument("--no-land", action="store_true", help="hold at the end instead of landing")
    ident.add_argument("--signing-key", metavar="KEY", help="MAVLink 2 signing key")
    ident.add_argument("--json", metavar="PATH", help="save the parameters, fit errors and the data here")
    ident.add_argument("--quiet", action="store_true", help="only the result")
    ident.set_defaults(func=_cmd_identify)

    replay = sub.add_parser(
        "replay",
        help="the game a telemetry log (.tlog) holds: trajectories, theta*, payoff, outcome, l_d / l_s",
        description="Replay a flown game from a .tlog (this project's --tlog, or MAVProxy's / QGroundControl's) "
        "as a result JSON and a Rerun recording (docs/logs-and-gcs.md).",
        allow_abbrev=False,
    )
    replay.add_argument("tlog", metavar="FLIGHT.tlog", help="the telemetry log")
    replay.add_argument("--scenario", required=True, metavar="SCENARIO.toml", help="the game that was played")
    replay.add_argument("--defender-sysid", type=int, metavar="N", help="the defender's MAVLink system id")
    replay.add_argument("--intruder-sysid", type=int, metavar="M", help="the intruder's MAVLink system id")
    replay.add_argument(
        "--sysid",
        action="append",
        metavar="NAME=N",
        help="a player's MAVLink system id (repeat per player; default: defenders 1..N, then intruders N+1..N+M)",
    )
    replay.add_argument(
        "--center", metavar="LAT,LON,ALT_M", help="hemisphere centre (default: the scenario's)"
    )
    replay.add_argument(
        "--start-s",
        type=_finite,
        metavar="S",
        help="the game's start on the defender's boot clock (s), when it cannot be found in the log",
    )
    replay.add_argument("--json", metavar="PATH", help="write the result JSON here")
    _rerun_flags(replay)
    replay.add_argument("--quiet", action="store_true", help="only the outcome")
    replay.set_defaults(func=_cmd_replay)

    _add_team_parser(sub)

    view = sub.add_parser("view", help="open a saved Rerun recording", allow_abbrev=False)
    view.add_argument("path", help="the .rrd file")
    view.add_argument(
        "--web", action="store_true", help="serve the web viewer on 127.0.0.1 and print its URL"
    )
    view.set_defaults(func=_cmd_view)

    from mission.experiments import build_experiment_parser

    build_experiment_parser(sub)

    bench = sub.add_parser(
        "bench",
        help="benchmarks (mission/bench: solver, team, physics, sim, loop, team-loop, recorder, soak, faults, experiment, firmware)",
        allow_abbrev=False,
    )
    bench.add_argument("what", choices=[*_BENCH_MODULES, *_BENCH_WITH_OPTIONS], help="what to measure")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument(
        "extra",
        nargs=argparse.REMAINDER,
        help="soak / faults / experiment / team-loop / firmware: their own options (see --help of each)",
    )
    bench.set_defaults(func=_cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``perimeter-mav``."""
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args))
    except CliError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except GameInputError as exc:
        print(f"perimeter-mav: {exc}", file=sys.stderr)
        return 2
    except (ScenarioError, EndpointError, TlogError) as exc:
        print(f"perimeter-mav: {exc}", file=sys.stderr)
        return 2
    except SimStartError as exc:
        print(f"perimeter-mav: could not start the simulated vehicles: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("perimeter-mav: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
