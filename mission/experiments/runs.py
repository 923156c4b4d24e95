"""Run specifications of both experiments and the function that executes one run on either model.

A :class:`RunSpec` is everything one run needs, picklable for the worker processes; :func:`execute` turns
it into one flat result-table row (scenario fields, seed, variation, every metric, the first-order
reference, wall time). ``point`` is the first-order game of the game core (point particles, perfect
control); ``sim`` the full stack on two lockstep ``perimeter-sim`` processes; ``sitl`` the same game on real
ArduPilot SITL (ArduCopter and Rover from a build, realtime, nominal: no seeded variation).
"""

from __future__ import annotations

import atexit
import contextlib
import json
import math
import signal
import threading
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass, replace
from importlib.resources import files
from pathlib import Path
from typing import Any, Protocol, cast

import numpy as np

from perimeter_mav.closedloop import POINT_MODEL, ClosedLoopModel
from perimeter_mav.game.breaching import solve
from perimeter_mav.game.pointgame import l_s_over_R
from perimeter_mav.records import GameResult
from perimeter_mav.runner.outcome import first_order_game
from perimeter_mav.runner.processes import SimPool
from perimeter_mav.scenario import Scenario, load_scenario, validate
from perimeter_mav.telemetry import TeeRecorder, record_result

# terminal reading of the comparative study -> (scenario game.terminal, game.l_s_event)
READINGS: dict[str, tuple[str, str]] = {
    "defender_base": ("defender_base", "defender_base"),
    "capture": ("outcome", "capture"),
}

_POOLS = threading.local()  # each worker thread's vehicles, kept between its runs


def worker_pool() -> SimPool:
    """The pool of perimeter-sim pairs of the calling worker (made on first use, stopped at its exit).

    A worker is a process of the local pool, the main process (``--workers 1``) or a thread of a Dask
    worker; each thread has its own pool (its vehicles serve one run at a time).
    """
    pool = getattr(_POOLS, "pool", None)
    if pool is None:
        pool = SimPool()
        _POOLS.pool = pool
        atexit.register(pool.close)
    return cast(SimPool, pool)


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One run of an experiment (see the module docstring)."""

    experiment: str  # "scale" | "compare"
    model: str  # "point" | "sim"
    R_m: float
    psi0_rad: float
    phi0_rad: float
    r0_m: float
    trial: int = 0
    seed: int = 0
    config: str = ""  # compare: configuration id "C1".."C7"
    strategy: str = "optimal"  # defender strategy
    reading: str = "outcome"  # compare: "defender_base" | "capture"; scale: "outcome"
    record_traj: bool = False
    vary: bool = False  # sim: seeded variation on
    fdm: str = "native"  # sim: the defender's flight-dynamics backend ("native" | "jsbsim")
    wind: str = ""  # sim: perimeter-sim --wind spec ("" = calm)
    rrd: bool = False  # sim: save a Rerun recording of the run under OUT/rrd/
    sitl_dir: str = ""  # sitl: the ArduPilot build the vehicles are started from
    speedup: float = 1.0  # sitl: realtime speed-up of the SITL vehicles (on their own physics)
    physics: str = "sitl"  # sitl: "sitl" (ArduPilot's own models, realtime) | "perimeter-sim" (lockstep)
    reuse: bool = True  # sim: play on the worker's pool of vehicles (reset per run) instead of fresh ones

    @property
    def key(self) -> str:
        """The resume key: a rerun skips every key already in the results."""
        world = ("" if self.fdm == "native" else f"|fdm={self.fdm}") + (
            f"|wind={self.wind}" if self.wind else ""
        )
        if self.model == "sitl":
            world += "|physics=perimeter-sim" if self.physics == "perimeter-sim" else f"|x{self.speedup:g}"
        if self.experiment == "scale":
            defender = "" if self.strategy == "optimal" else f"|defender={self.strategy}"
            return f"scale|{self.model}|R={self.R_m:g}|trial={self.trial}{defender}{world}"
        return f"compare|{self.model}|{self.config}|{self.strategy}|{self.reading}|trial={self.trial}{world}"


def base_scenario(experiment: str) -> Scenario:
    """The experiment's base scenario (``mission/scale.toml`` or ``mission/compare.toml``)."""
    return load_scenario(str(files("mission") / f"{experiment}.toml"))


def defender_model(spec: RunSpec) -> ClosedLoopModel:
    """The closed loop the ``predictive`` defender plans on in this run.

    ``point``: the point particle's own (no lag: the optimal defender exactly); ``sim``: perimeter-sim's
    quadrotor on the run's flight dynamics, as ``perimeter-mav identify`` fitted it
    (``mission/models/perimeter-sim-FDM.json``); ``sitl``: ArduCopter SITL's
    (``mission/models/ardupilot-copter-sitl-xS.json``, S the speed-up it was identified at), on
    perimeter-sim's physics ArduCopter's there (``ardupilot-copter-perimeter-sim.json``).
    """
    if spec.model == "point":
        return POINT_MODEL
    models = files("mission") / "models"
    if spec.model == "sitl" and spec.physics == "perimeter-sim":
        path = models / "ardupilot-copter-perimeter-sim.json"
    elif spec.model == "sitl":  # identified at the run's speed-up where there is such a model, else at x1
        path = models / f"ardupilot-copter-sitl-x{spec.speedup:g}.json"
        path = path if path.is_file() else models / "ardupilot-copter-sitl-x1.json"
    else:
        path = models / f"perimeter-sim-{spec.fdm}.json"
    text = path.read_text(encoding="utf-8")
    return ClosedLoopModel.from_json(json.loads(text)["model"])


def scenario_for(spec: RunSpec) -> Scenario:
    """The nominal scenario of a run (before the sim model's seeded variation)."""
    s = base_scenario(spec.experiment)
    s = replace(
        s,
        name=f"{s.name} [{spec.key}]",
        R_m=spec.R_m,
        psi0_rad=spec.psi0_rad,
        phi0_rad=spec.phi0_rad,
        r0_m=spec.r0_m,
        defender_strategy=spec.strategy,
    )
    if spec.strategy == "predictive":
        s = s.with_defender_model(defender_model(spec))
    if spec.experiment == "compare":
        terminal, l_s_event = READINGS[spec.reading]
        s = replace(s, terminal=terminal, l_s_event=l_s_event)  # type: ignore[arg-type]
    # time limit: three times a bound on the first-order game time (at least the file's)
    t_bound_s = (s.r0_m - s.R_m) / s.intruder_speed_mps + math.pi * s.R_m / s.defender_speed_mps
    s = replace(s, max_game_time_s=max(s.max_game_time_s, 3.0 * t_bound_s + 30.0))
    return validate(s)


def theory_l_d_over_R(s: Scenario) -> float:
    """The first-order value of l_d / R under optimal play: ``v_D p(z0) / R`` (scale invariant)."""
    sol = solve(s.psi0_rad, s.phi0_rad, s.r0_m, s.R_m, s.nu, v_D=s.defender_speed_mps)
    return s.defender_speed_mps * sol.payoff_s / s.R_m


class _Outcome(Protocol):
    """A game's outcome: a first-order game's or one on vehicles."""

    @property
    def winner(self) -> str | None: ...
    @property
    def terminal_event(self) -> str: ...
    @property
    def t_final_s(self) -> float | None: ...
    @property
    def l_d_over_R(self) -> float | None: ...
    @property
    def l_s_over_R(self) -> float | None: ...


class _AtBase(Protocol):
    """Both positions when the defender reached the base."""

    @property
    def t_s(self) -> float: ...
    @property
    def defender_pos_g_m(self) -> Any: ...
    @property
    def intruder_pos_g_m(self) -> Any: ...


def outcome_columns(res: _Outcome, base: _AtBase | None, R_m: float) -> dict[str, Any]:
    """A game's outcome as row columns: winner, terminal event, time, l_d / R, l_s / R, the base reached."""
    return {
        "winner": res.winner,
        "terminal_event": res.terminal_event,
        "t_final_s": res.t_final_s,
        "l_d_over_R": res.l_d_over_R,
        "l_s_over_R": res.l_s_over_R,
        "t_defender_base_s": None if base is None else base.t_s,
        "l_s_at_defender_base_over_R": None
        if base is None
        else l_s_over_R(np.asarray(base.defender_pos_g_m), np.asarray(base.intruder_pos_g_m), R_m),
    }


def play_point(s: Scenario, *, record: bool) -> tuple[dict[str, Any], dict[str, np.ndarray] | None]:
    """The first-order game of a scenario (exactly the runner's first-order reference, with trajectories)."""
    res = first_order_game(s, record=record)
    out = outcome_columns(res, res.events.get("defender_base"), s.R_m)
    traj = None
    if record:
        traj = {
            "t_s": res.t_s,
            "defender_pos_g_m": res.defender_traj_g_m,
            "intruder_pos_g_m": res.intruder_traj_g_m,
        }
    return out, traj


def _scenario_columns(s: Scenario) -> dict[str, Any]:
    d = s.to_json()
    keep: tuple[str, ...] = (
        "R_m",
        "psi0_rad",
        "phi0_rad",
        "r0_m",
        "nu",
        "defender_strategy",
        "intruder_strategy",
        "defender_speed_mps",
        "intruder_speed_mps",
        "dl_m",
        "dl_prime_m",
        "loop_rate_hz",
        "command_mode",
        "terminal",
        "l_s_event",
        "max_game_time_s",
    )
    if s.defender_strategy == "predictive":
        keep += ("model_lag_s", "model_delay_s", "model_accel_max_mps2", "model_jerk_max_mps3")
    return {f"scn_{k}": d[k] for k in keep}


def execute(spec: RunSpec, out_dir: str) -> dict[str, Any]:
    """Run one spec; always returns a row (``status`` ok, failed or interrupted)."""
    t0 = time.monotonic()
    row: dict[str, Any] = {
        "key": spec.key,
        "experiment": spec.experiment,
        "model": spec.model,
        "R_m": spec.R_m,
        "trial": spec.trial,
        "seed": spec.seed,
        "config": spec.config,
        "strategy": spec.strategy,
        "reading": spec.reading,
    }
    try:
        with _ctrl_c_interrupts_the_run():
            s = scenario_for(spec)
            row["theory_l_d_over_R"] = theory_l_d_over_R(s) if spec.experiment == "scale" else None
            nominal_fo, traj = play_point(s, record=spec.record_traj and spec.model == "point")
            row.update({f"fo_nominal_{k}": v for k, v in nominal_fo.items()})
            if spec.model == "point":
                row.update(_scenario_columns(s))
                row.update(nominal_fo)
                row.update({f"fo_{k}": v for k, v in nominal_fo.items()})
                row["status"] = "ok"
            else:
                traj = _play_on_vehicles(spec, s, out_dir, row)
            if traj is not None and row["status"] == "ok":
                tdir = Path(out_dir) / "traj"
                tdir.mkdir(parents=True, exist_ok=True)
                np.savez_compressed(tdir / f"{traj_name(spec.key)}.npz", **traj)  # type: ignore[arg-type]
    except KeyboardInterrupt:
        row["status"] = "interrupted"
    except Exception as exc:  # a failed run is recorded (and retried on resume), never fatal
        row["status"] = "failed"
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc(limit=5)
    row["wall_s"] = time.monotonic() - t0
    return row


def _play_on_vehicles(
    spec: RunSpec, s: Scenario, out_dir: str, row: dict[str, Any]
) -> dict[str, np.ndarray] | None:
    """The run on vehicles (``sim`` or ``sitl``): its columns into ``row``; returns its trajectory, if kept."""
    from mission.experiments.simrun import (
        TrajectoryRecorder,
        VariationModel,
        apply_variation,
        draw_variation,
        run_sim_varied,
    )

    v = draw_variation(spec.seed, VariationModel() if spec.vary and spec.model == "sim" else None)
    sv = apply_variation(s, v)
    row.update(_scenario_columns(sv))
    row.update(v.flat())
    fo_run, _ = play_point(sv, record=False)  # first-order game of the varied scenario
    row.update({f"fo_{k}": val for k, val in fo_run.items()})
    rec = TrajectoryRecorder() if spec.record_traj else None
    recorders: list[Any] = [] if rec is None else [rec]
    if spec.rrd:
        recorders.append(_rrd_recorder(spec, sv, out_dir))
    fan = TeeRecorder(*recorders) if recorders else None
    try:
        if spec.model == "sitl":
            result = run_sitl(sv, spec, recorder=fan)
        else:
            pool = worker_pool() if spec.reuse else None
            result = run_sim_varied(sv, v, recorder=fan, fdm=spec.fdm, wind=spec.wind, pool=pool)
        if fan is not None:
            record_result(fan, result)
    finally:
        if fan is not None:
            fan.close()
    row["fdm"], row["wind"] = spec.fdm, spec.wind
    row.update(_result_columns(result, sv))
    return None if rec is None else rec.arrays()


def _rrd_recorder(spec: RunSpec, s: Scenario, out_dir: str) -> Any:
    """The Rerun recorder that saves the run under ``OUT/rrd/``."""
    from perimeter_mav.telemetry import make_recorder

    rrd_dir = Path(out_dir) / "rrd"
    rrd_dir.mkdir(parents=True, exist_ok=True)
    return make_recorder(
        rrd_path=str(rrd_dir / f"{traj_name(spec.key)}.rrd"),
        rerun=None,
        rerun_url=None,
        nu=s.nu,
        defender_speed_mps=s.defender_speed_mps,
    )


def _result_columns(result: GameResult, s: Scenario) -> dict[str, Any]:
    """A game on vehicles as row columns: outcome, metrics, the loop's figures, the run's status."""
    cols = outcome_columns(result, result.defender_base, s.R_m)
    cols["sim_ticks"] = result.loop.ticks
    cols["sim_realtime_factor"] = result.loop.realtime_factor
    cols["sim_game_wall_s"] = result.loop.wall_s
    starts = result.event_times("game start")
    cols["sim_start_procedure_s"] = starts[0] if starts else None
    cols["error"] = result.error
    if result.terminal_event == "interrupted":
        cols["status"] = "interrupted"
    elif result.error or (result.winner is None and result.terminal_event != "timeout"):
        cols["status"] = "failed"
    else:
        cols["status"] = "ok"
    return cols


def run_sitl(s: Scenario, spec: RunSpec, *, recorder: Any = None) -> GameResult:
    """The nominal game on real ArduPilot SITL (ArduCopter defender, Rover intruder).

    On ArduPilot's own physics in realtime at the spec's speed-up, or on perimeter-sim's in lockstep
    (``spec.physics``, with the spec's flight dynamics and wind).
    """
    from mission.firmware import firmware_airframes
    from perimeter_mav.runner.demo import run_sitl_game
    from perimeter_mav.runner.firmware import PhysicsOptions

    physics = None
    if spec.physics == "perimeter-sim":
        physics = PhysicsOptions(fdm=spec.fdm, wind=spec.wind or None, seed=spec.seed)
    return run_sitl_game(
        s, autopilot="ardupilot", sitl_dir=spec.sitl_dir, speedup=spec.speedup, recorder=recorder,
        log=lambda _m: None, warn=lambda _m: None, physics=physics,
        airframes=firmware_airframes() if physics is not None else None,
    )  # fmt: skip


FILES_KEY = "_files"  # a detached run's row: the files it made, {path under OUT: bytes}


def execute_detached(spec: RunSpec) -> dict[str, Any]:
    """Run one spec on a machine that does not share the store's file system (a Dask worker).

    The run writes its files (trajectory, recording) into a scratch directory; they come back in the row
    under ``FILES_KEY`` as ``{path relative to OUT: bytes}`` for the caller to write into the store.
    """
    import tempfile

    with tempfile.TemporaryDirectory(prefix="perimeter-run-") as tmp:
        row = execute(spec, tmp)
        root = Path(tmp)
        row[FILES_KEY] = {
            str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
        }
    return row


def _ignore_between_runs(signum: int, frame: object) -> None:
    """A pool worker's Ctrl-C handler while no run is in progress: ignored (the pool must not break)."""


def worker_init() -> None:
    """Worker process: Ctrl-C interrupts a run in progress (cleanly, vehicles stopped), else is ignored."""
    signal.signal(signal.SIGINT, _ignore_between_runs)


@contextlib.contextmanager
def _ctrl_c_interrupts_the_run() -> Iterator[None]:
    """In a pool worker (:func:`worker_init`), Ctrl-C raises KeyboardInterrupt while a run is in progress.

    Elsewhere (the main process, a Dask worker's thread) Ctrl-C keeps whatever it does there.
    """
    if signal.getsignal(signal.SIGINT) is not _ignore_between_runs:
        yield
        return
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, _ignore_between_runs)


def traj_name(spec_key: str) -> str:
    """File stem of a run's trajectory under ``DIR/traj``."""
    return spec_key.replace("|", "_").replace("=", "")


def finite(x: Any) -> bool:
    """Whether ``x`` is a finite number."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
