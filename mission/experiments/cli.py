"""``perimeter-mav experiment scale|compare``: run an experiment, resumably, in parallel, with a report.

:func:`experiment_main` is the whole command; :func:`build_experiment_parser` adds the ``experiment``
subcommand to the CLI's subparsers. Results go to ``DIR`` (default ``results/experiments/WHICH-MODEL``):
``results.jsonl`` (appended per run), ``results.csv`` / ``results.json`` (one row per run),
``summary.csv`` / ``summary.json`` (compare: also ``summary_by_config.*``; each file one table), the PNG
plots, ``traj/*.npz`` and ``report.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tqdm import tqdm

from mission.experiments import compare, scale, teams
from mission.experiments.runs import FILES_KEY, RunSpec, execute, execute_detached, worker_init, worker_pool
from mission.experiments.store import ResultStore, write_csv
from mission.experiments.teams import TeamRunSpec

AnySpec = RunSpec | TeamRunSpec


def _cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


# Parallel local runs: one per core. A lockstep run keeps about one core busy (runner, then both vehicles at
# once), so more workers than cores only add contention: on 2 cores the full sim scale sweep took 120 s with
# 3 workers against 98 s with 2, at 98 % CPU both times (the extra game's processes cost CPU per tick).
DEFAULT_WORKERS = max(1, _cores())
DEFAULT_TRIALS = {("scale", "point"): 1, ("scale", "sim"): 3, ("compare", "point"): 1, ("compare", "sim"): 1,
                  ("scale", "sitl"): 1, ("compare", "sitl"): 1, ("teams", "point"): teams.TRIALS}  # fmt: skip


def _specs(
    which: str,
    model: str,
    trials: int,
    radii: list[float] | None,
    strategies: list[str] | None = None,
    defender_strategy: str = "optimal",
) -> list[RunSpec]:
    if which == "scale":
        return scale.specs(model, list(radii) if radii else list(scale.RADII_M), trials, defender_strategy)
    return compare.specs(model, trials, strategies=strategies)


def _execute_any(spec: AnySpec, out_dir: str) -> dict[str, Any]:
    """Run one spec of any experiment (the workers' entry point)."""
    if isinstance(spec, TeamRunSpec):
        return teams.execute(spec, out_dir)
    return execute(spec, out_dir)


def _execute_detached_any(spec: AnySpec) -> dict[str, Any]:
    """Run one spec of any experiment on a Dask worker (files, if any, back in the row)."""
    if isinstance(spec, TeamRunSpec):
        return teams.execute(spec, "")
    return execute_detached(spec)


def _cost(spec: AnySpec) -> float:
    """How long a run is expected to take, relatively (longest first)."""
    return spec.cost if isinstance(spec, TeamRunSpec) else spec.r0_m


def run_specs(
    specs: Sequence[AnySpec],
    store: ResultStore,
    *,
    workers: int,
    desc: str,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    dask: str | None = None,
) -> tuple[int, int, bool]:
    """Run every spec not yet done; returns (ok, failed, interrupted). Rows are stored as they finish.

    ``dask``: the address of a running ``dask.distributed`` scheduler: every run is a task on its workers
    (each keeps its own pool of vehicles); rows come back here and are appended to the store by this
    process. Otherwise local: ``workers`` processes, or this one.
    """
    done = store.done_keys()
    # Longest first (the intruder's distance r0 sets both the start transit and the game's length): with
    # the longest runs last, the sweep's end had one worker busy and the others idle. Results do not depend
    # on the order (rows carry their keys; a reused vehicle gives what a fresh one gives).
    todo = sorted((s for s in specs if s.key not in done), key=lambda s: -_cost(s))
    ok = failed = 0
    interrupted = False
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc=desc, unit="run", dynamic_ncols=True)

    def take(row: dict[str, Any]) -> None:
        nonlocal ok, failed, interrupted
        if row.get("status") == "interrupted":
            interrupted = True
            return  # not recorded: the run is redone on resume
        store.append(row)
        if row.get("status") == "ok":
            ok += 1
        else:
            failed += 1
            tqdm.write(f"run {row['key']} failed: {row.get('error')}")
        bar.update(1)
        if on_row is not None:
            on_row(row)

    try:
        if dask is not None:
            _run_dask(todo, store, dask, take)
        elif workers <= 1 or len(todo) <= 1:
            try:
                for spec in todo:
                    take(_execute_any(spec, str(store.dir)))
                    if interrupted:
                        break
            finally:
                worker_pool().close()
        else:
            _run_pool(todo, store, workers, take)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    return ok, failed, interrupted


def _run_pool(
    todo: list[AnySpec], store: ResultStore, workers: int, take: Callable[[dict[str, Any]], None]
) -> None:
    ctx = get_context("spawn")
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=worker_init)
    futures: dict[Future[dict[str, Any]], AnySpec] = {}
    try:
        futures = {ex.submit(_execute_any, spec, str(store.dir)): spec for spec in todo}
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for fut in finished:
                take(_row_of(fut, futures[fut]))
    except KeyboardInterrupt:
        tqdm.write(
            "interrupted: stopping the runs in flight (their vehicles are put in hold and stopped) ..."
        )
        for fut in futures:
            fut.cancel()
        for proc in list(getattr(ex, "_processes", {}).values()):  # forward Ctrl-C if only we got it
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(proc.pid, signal.SIGINT)
        running = [f for f in futures if not f.cancelled()]
        deadline = time.monotonic() + 60.0
        for fut in running:
            try:
                row = fut.result(timeout=max(deadline - time.monotonic(), 0.1))
            except BaseException:
                continue
            if not fut.done() or row.get("status") == "interrupted":
                continue
            take(row)
        raise
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


class DaskError(RuntimeError):
    """The Dask scheduler cannot be reached or used (names the address)."""


def _run_dask(
    todo: list[AnySpec], store: ResultStore, address: str, take: Callable[[dict[str, Any]], None]
) -> None:
    """Every run as a task on a Dask cluster; rows taken (and stored here) as tasks finish.

    A worker that dies takes its tasks in flight with it; the scheduler gives them to another worker (up to
    its ``allowed-failures``, 3 by default), so every run is still done once its result arrives here, and a
    run whose task failed for good is recorded as failed (redone on resume) like a local one.
    """
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise DaskError(
            "--dask needs the 'distributed' package (pip install 'perimeter-mav[dask]')"
        ) from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise DaskError(f"--dask {address}: cannot reach the scheduler ({exc})") from None
    futures: dict[Any, AnySpec] = {}
    try:
        for spec in todo:
            fut = client.submit(_execute_detached_any, spec, key=f"run-{spec.key}", pure=False)
            futures[fut] = spec
        for fut in as_completed(list(futures)):
            row = _row_of(fut, futures[fut])
            for rel, data in row.pop(FILES_KEY, {}).items():  # the run's files, made on the worker
                path = store.dir / rel
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
            take(row)
    except KeyboardInterrupt:
        tqdm.write("interrupted: cancelling the runs on the cluster ...")
        client.cancel(list(futures))
        raise
    finally:
        client.close()


def _row_of(fut: Future[dict[str, Any]], spec: AnySpec) -> dict[str, Any]:
    try:
        return fut.result()
    except BaseException as exc:  # a worker that died: record the failure, redo on resume
        return {"key": spec.key, "experiment": spec.experiment, "model": spec.model, "status": "failed",
                "error": f"worker: {type(exc).__name__}: {exc}", "wall_s": 0.0}  # fmt: skip


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _md_table(rows: list[dict[str, Any]], columns: list[str]) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def _scale_outputs(
    rows: list[dict[str, Any]], out: Path, model: str
) -> tuple[dict[str, list[dict[str, Any]]], list[tuple[str, list[dict[str, Any]], list[str]]], list[str]]:
    """The scale sweep's summary table, plots and report sections."""
    table = scale.summary(rows)
    plots = scale.plot(rows, table, out, model) if rows else []
    cols = ["R_m", "runs", "intruder_wins", "l_d_over_R_mean", "l_d_over_R_std", "l_d_over_R_min",
            "l_d_over_R_max", "first_order_l_d_over_R", "dyn_minus_fo_mean", "dyn_minus_fo_std", "t_final_s_mean", "wall_s_mean"]  # fmt: skip
    sections = [("Summary", [t for t in table if "strategy" not in t], cols)]
    if any("strategy" in t for t in table):
        strategy_cols = ["strategy", "R_m", "runs", "intruder_wins", "l_d_over_R_mean", "l_d_over_R_std",
                         "minus_optimal_mean", "minus_optimal_std", "first_order_l_d_over_R"]  # fmt: skip
        sections.append(("Per strategy", [t for t in table if "strategy" in t], strategy_cols))
    return {"summary": table}, sections, plots


def _compare_outputs(
    rows: list[dict[str, Any]], out: Path, model: str, strategies: list[str] | None
) -> tuple[dict[str, list[dict[str, Any]]], list[tuple[str, list[dict[str, Any]], list[str]]], list[str]]:
    """The comparison's two tables (summary: per strategy; summary_by_config: per configuration), plots, report."""
    per_strategy = compare.summary(rows, strategies)
    per_config = compare.by_config(rows, strategies)
    plots = compare.plot(per_config, out, model, strategies) if rows else []
    chosen = list(strategies or compare.STRATEGIES)
    cols = ["config", "reading", "psi0_rad", "phi0_rad", "r0_over_R"]
    for suffix in ("l_s_over_R_mean", "first_order_l_s_over_R", "defender_wins"):
        cols += [f"{strat}_{suffix}" for strat in chosen]
    if {"optimal", "baseline"} <= set(chosen):
        cols += ["baseline_better", "first_order_baseline_better"]
    sections = [("Summary", per_config, cols)]
    if strategies is not None:
        strategy_cols = ["config", "strategy", "reading", "trials", "l_s_over_R_mean", "l_s_over_R_std",
                         "minus_optimal_mean", "minus_optimal_std", "first_order_l_s_over_R", "defender_wins"]  # fmt: skip
        sections.append(("Per strategy", per_strategy, strategy_cols))
    return {"summary": per_strategy, "summary_by_config": per_config}, sections, plots


def write_outputs(
    which: str,
    model: str,
    store: ResultStore,
    elapsed_s: float,
    note: str = "",
    strategies: list[str] | None = None,
) -> list[str]:
    """Summary tables (each one table, as CSV and JSON), plots and ``report.md`` from the rows stored so far.

    ``strategies`` (compare ``--strategies``): the defender strategies compared; with it the report has a
    section per configuration and strategy as well.
    """
    out = store.dir
    rows = store.rows()
    failed = store.rows(status="failed")
    if which == "scale":
        tables, sections, plots = _scale_outputs(rows, out, model)
        title = "Parametric analysis over scale (paper Figs. 7, 8)"
    else:
        tables, sections, plots = _compare_outputs(rows, out, model, strategies)
        title = "Comparative study of strategies (paper Fig. 9)"
    written = ["results.csv", "results.json"]
    for stem, table in tables.items():
        (out / f"{stem}.json").write_text(json.dumps(table, indent=1) + "\n", encoding="utf-8")
        write_csv(out / f"{stem}.csv", table)
        written += [f"{stem}.csv", f"{stem}.json"]
    walls = [float(r.get("wall_s") or 0.0) for r in rows]
    lines = [
        f"# {title}: model `{model}`",
        "",
        f"{len(rows)} completed runs, {len(failed)} failed (retried on the next invocation); this invocation "
        f"took {elapsed_s:.1f} s; run wall time total {sum(walls):.1f} s, mean {sum(walls) / max(len(walls), 1):.2f} s. "
        "What is run and why: docs/experiments.md. Every run: `results.csv` / `results.json`.",
        "",
    ]
    if note:
        lines += [note, ""]
    for heading, table_rows, columns in sections:
        lines += [f"## {heading}", "", _md_table(table_rows, columns), ""]
    for p in plots:
        lines += [f"![{p}]({p})", ""]
    if failed:
        lines += ["## Failed runs", ""] + [f"- `{r['key']}`: {r.get('error')}" for r in failed[:20]] + [""]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")
    return [*written, "report.md", *plots]


def _argument_error(
    which: str,
    *,
    model: str,
    trials: int | None,
    radii: list[float] | None,
    workers: int,
    rrd: bool,
    fdm: str,
    wind: str,
    strategies: list[str] | None,
    defender_strategy: str,
    sitl_dir: str,
    speedup: float,
    physics: str = "sitl",
) -> str | None:
    """What is wrong with the arguments of ``experiment_main`` (one line), or None."""
    if which not in ("scale", "compare"):
        return f"unknown experiment {which!r}: scale or compare"
    if model not in ("point", "sim", "sitl"):
        return f"--model {model!r}: point, sim or sitl"
    if physics not in ("sitl", "perimeter-sim"):
        return f"--physics {physics!r}: sitl or perimeter-sim"
    if physics == "perimeter-sim" and model != "sitl":
        return "--physics perimeter-sim applies to --model sitl (the firmware on perimeter-sim's physics)"
    if model == "sitl":
        if not sitl_dir:
            return "--model sitl needs --sitl-dir PATH (an ArduPilot build) or PMAV_ARDUPILOT_SITL"
        if physics == "perimeter-sim":
            if rrd:
                return "--model sitl --physics perimeter-sim: --rrd is perimeter-sim's own vehicles'"
        elif not (speedup > 0 and speedup <= 20) or rrd or fdm != "native" or wind:
            return (
                "--model sitl: --speedup in (0, 20]; --rrd, --fdm and --wind are perimeter-sim's (--fdm and "
                "--wind also with --physics perimeter-sim)"
            )
    if trials is not None and trials < 1:
        return f"--trials {trials}: must be >= 1"
    if radii is not None and (not radii or any(not (r > 0 and r < 1e5) for r in radii)):
        return f"--radii {radii}: positive radii in metres"
    if radii is not None and which != "scale":
        return "--radii applies to the scale experiment only"
    if workers < 1:
        return f"--workers {workers}: must be >= 1"
    from perimeter_mav.strategy import strategy_names

    known = strategy_names("defender")
    if strategies is not None:
        bad = [n for n in strategies if n not in known] or ([] if strategies else ["(none)"])
        if which != "compare" or bad or len(set(strategies)) != len(strategies):
            why = (
                "applies to the compare experiment only"
                if which != "compare"
                else f"defender strategies, comma-separated, each once, from {', '.join(known)}"
            )
            return f"--strategies {','.join(strategies)}: {why}"
    if defender_strategy != "optimal" and (which != "scale" or defender_strategy not in known):
        why = "applies to the scale experiment only" if which != "scale" else f"one of {', '.join(known)}"
        return f"--defender-strategy {defender_strategy}: {why}"
    return None


def experiment_main(
    which: str,
    *,
    model: str,
    trials: int | None,
    radii: list[float] | None,
    workers: int,
    out_dir: str,
    rrd: bool,
    fdm: str = "native",
    wind: str = "",
    strategies: list[str] | None = None,
    defender_strategy: str = "optimal",
    sitl_dir: str = "",
    speedup: float = 5.0,
    physics: str = "sitl",
    dask: str | None = None,
    reuse: bool = True,
) -> int:
    """Run experiment ``which`` ("scale" or "compare") on ``model`` ("point" or "sim"); 0 if complete.

    ``strategies``: the defender strategies of the comparison (default optimal, baseline);
    ``defender_strategy``: the defender of the scale sweep (default optimal).

    Exit codes: 0 every run done, 1 some runs failed, 130 interrupted (what finished is kept: rerun the
    same command to resume), 2 bad arguments.
    """
    if model == "sitl":
        sitl_dir = sitl_dir or os.environ.get("PMAV_ARDUPILOT_SITL", "")
    why = _argument_error(which, model=model, trials=trials, radii=radii, workers=workers, rrd=rrd, fdm=fdm,
                          wind=wind, strategies=strategies, defender_strategy=defender_strategy,
                          sitl_dir=sitl_dir, speedup=speedup, physics=physics)  # fmt: skip
    if why is not None:
        print(f"perimeter-mav experiment: {why}", file=sys.stderr)
        return 2
    note = ""
    if model == "point" and (rrd or fdm != "native" or wind):
        note = "--rrd, --fdm and --wind apply to --model sim (the first-order game has no vehicles)"
        print(note)
    if wind:
        from sim.wind import WindError, parse_wind

        try:
            parse_wind(wind)
        except WindError as exc:
            print(f"perimeter-mav experiment: --wind: {exc}", file=sys.stderr)
            return 2
    n_trials = trials if trials is not None else DEFAULT_TRIALS[(which, model)]
    specs = _specs(which, model, n_trials, radii, strategies, defender_strategy)
    if model == "sim":
        specs = [dataclasses.replace(sp, fdm=fdm, wind=wind, rrd=rrd, reuse=reuse) for sp in specs]
    elif model == "sitl":
        specs = [
            dataclasses.replace(
                sp, sitl_dir=sitl_dir, speedup=speedup, vary=False, physics=physics, fdm=fdm, wind=wind
            )
            for sp in specs
        ]
    store = ResultStore(out_dir, which, model)
    t0 = time.monotonic()
    try:
        ok, failed, interrupted = run_specs(
            specs, store, workers=workers, desc=f"{which} ({model})", dask=dask
        )
    except DaskError as exc:
        print(f"perimeter-mav experiment: {exc}", file=sys.stderr)
        return 2
    files = write_outputs(which, model, store, time.monotonic() - t0, note, strategies)
    print(f"{which} ({model}): {ok} runs done now, {failed} failed, {len(store.done_keys() & {s.key for s in specs})}"
          f"/{len(specs)} complete; outputs in {out_dir}: {', '.join(files)}")  # fmt: skip
    if interrupted:
        print("interrupted: completed runs are saved; rerun the same command to resume", file=sys.stderr)
        return 130
    return 1 if failed else 0


def _radii(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: comma-separated radii in metres, e.g. 3,10,100"
        ) from None
    if not values:
        raise argparse.ArgumentTypeError(f"{text!r}: at least one radius")
    return values


def _sizes(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: comma-separated team sizes, e.g. 1,2,3,5,10,20"
        ) from None
    if not values or any(not 1 <= v <= 1000 for v in values) or len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"{text!r}: team sizes from 1 to 1000, each once")
    return values


def _names(text: str) -> list[str]:
    return [v for v in text.replace(" ", "").split(",") if v]


def _cmd_experiment(args: argparse.Namespace) -> int:
    out = args.out or str(Path("results") / "experiments" / f"{args.which}-{args.model}")
    if args.which == "teams":
        from mission.experiments.teamrun import teams_main

        return teams_main(args, out)
    return experiment_main(
        args.which,
        model=args.model,
        trials=args.trials,
        radii=args.radii,
        workers=args.workers,
        out_dir=out,
        rrd=args.rrd,
        fdm=args.fdm,
        wind=args.wind or "",
        strategies=args.strategies,
        defender_strategy=args.defender_strategy,
        sitl_dir=args.sitl_dir or "",
        speedup=args.speedup,
        physics=args.physics,
        dask=args.dask,
        reuse=not args.fresh_vehicles,
    )


def build_experiment_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``experiment`` subcommand to an argparse subparsers object; returns its parser.

    ``experiment scale|compare [--model point|sim] [--trials N] [--radii LIST] [--workers N] [--out DIR]
    [--rrd]``; its ``func`` default takes the parsed Namespace and returns the exit code.
    """
    p: argparse.ArgumentParser = subparsers.add_parser(
        "experiment",
        help="the paper's experiments: scale (Figs. 7, 8), compare (Fig. 9), teams (N v N), resumable",
        description="Run the paper's parametric analysis over scale or its comparative study of strategies "
        "on the first-order game (point) or the full stack (sim), or the team experiment (assignment policies "
        "against team size, point or sim). Rerun the same command to resume.",
        allow_abbrev=False,
    )
    p.add_argument("which", choices=["scale", "compare", "teams"], help="which experiment")
    p.add_argument(
        "--model",
        choices=["point", "sim", "sitl"],
        default="point",
        help="world model (default point; sitl: real ArduPilot SITL, --sitl-dir)",
    )
    p.add_argument(
        "--trials",
        type=int,
        default=None,
        help="trials per radius / configuration / team size (default: sim scale 3, teams 200 point and 20 sim, else 1)",
    )
    p.add_argument(
        "--radii",
        type=_radii,
        default=None,
        metavar="LIST",
        help="scale: radii in metres, e.g. 3,10,100 (default: the 22 radii)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=DEFAULT_WORKERS,
        help=f"parallel runs (default {DEFAULT_WORKERS}: one per core)",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="output directory (default results/experiments/WHICH-MODEL)",
    )
    p.add_argument(
        "--rrd", action="store_true", help="sim: save a Rerun recording of every run under OUT/rrd/"
    )
    p.add_argument(
        "--fdm", choices=["native", "jsbsim"], default="native", help="sim: the defender's flight dynamics"
    )
    p.add_argument(
        "--wind", metavar="SPEC", help="sim: wind for both vehicles, e.g. 'steady=3,0,0;turb=light;seed=7'"
    )
    p.add_argument(
        "--sitl-dir", metavar="PATH", help="sitl: the ArduPilot build (default PMAV_ARDUPILOT_SITL)"
    )
    p.add_argument("--speedup", type=float, default=5.0, help="sitl: SITL speed-up (default 5)")
    p.add_argument(
        "--physics",
        choices=["sitl", "perimeter-sim"],
        default="sitl",
        help="sitl: ArduPilot's own physics (realtime, --speedup) or perimeter-sim's, driven by the firmware's "
        "motor outputs (lockstep; --fdm, --wind; docs/firmware-physics.md)",
    )
    p.add_argument(
        "--strategies",
        type=_names,
        default=None,
        metavar="LIST",
        help="compare: defender strategies, e.g. optimal,baseline,predictive (default optimal,baseline)",
    )
    p.add_argument(
        "--defender-strategy",
        default="optimal",
        metavar="NAME",
        help="scale: the defender's strategy, e.g. predictive (default optimal)",
    )
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run every run as a task on this dask.distributed scheduler (e.g. tcp://10.0.0.5:8786); "
        "results are stored here",
    )
    p.add_argument(
        "--sizes",
        type=_sizes,
        default=None,
        metavar="LIST",
        help="teams: team sizes N (N defenders v N intruders), e.g. 1,2,3,5,10,20 (the default; sim: 1,2,3,5)",
    )
    p.add_argument(
        "--policies",
        type=_names,
        default=None,
        metavar="LIST",
        help="teams: assignment policies, e.g. matching,greedy,nearest (the default)",
    )
    p.add_argument(
        "--fresh-vehicles",
        action="store_true",
        help="sim: start the vehicle processes of every run afresh instead of reusing a worker's (same results)",
    )
    p.set_defaults(func=_cmd_experiment)
    return p
