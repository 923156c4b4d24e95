"""``perimeter-mav experiment teams``: the team experiment on the experiments' store, workers and Dask.

Outputs in DIR (default ``results/experiments/teams-MODEL``): ``results.jsonl`` / ``results.csv`` /
``results.json`` (one row per run: size, trial, policy), ``summary.csv`` / ``summary.json`` (exactly
:data:`mission.experiments.teams.SUMMARY_COLUMNS`), ``comparison.csv`` (matching against the others, paired),
``shortfalls.csv`` (trials below the guarantee, with what happened), ``captured_share_vs_size.png`` and
``report.md``; ``--model sim`` also ``sim_vs_point.csv`` / ``.json`` (the share on vehicles beside the point
model's, :data:`mission.experiments.teams.VERSUS_POINT_COLUMNS`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from mission.experiments import teams
from mission.experiments.cli import DaskError, _md_table, run_specs
from mission.experiments.store import ResultStore, write_csv
from perimeter_mav.game.assignment import policy_names

TABLES_PERIOD_S = 10.0  # results.csv / .json rewritten at most this often while the runs go (and at the end)


def _error(text: str) -> int:
    print(f"perimeter-mav experiment teams: {text}", file=sys.stderr)
    return 2


def teams_main(args: argparse.Namespace, out_dir: str) -> int:
    """The ``experiment teams`` command from its parsed arguments (the other experiments' flags refused)."""
    foreign = [
        flag
        for flag, given in (
            ("--radii", args.radii is not None),
            ("--strategies", args.strategies is not None),
            ("--defender-strategy", args.defender_strategy != "optimal"),
            ("--rrd", args.rrd),
            ("--fdm", args.fdm != "native"),
            ("--wind", bool(args.wind)),
            ("--sitl-dir", bool(args.sitl_dir)),
            ("--physics", getattr(args, "physics", "sitl") != "sitl"),
        )
        if given
    ]
    if foreign:
        return _error(f"{foreign[0]} applies to the scale / compare experiments (teams: --sizes, --policies)")
    return teams_experiment(
        model=args.model,
        sizes=args.sizes,
        trials=args.trials,
        policies=args.policies,
        workers=args.workers,
        out_dir=out_dir,
        dask=args.dask,
        reuse=not args.fresh_vehicles,
    )


def teams_experiment(
    *,
    model: str = "point",
    sizes: list[int] | None = None,
    trials: int | None = None,
    policies: list[str] | None = None,
    workers: int = 1,
    out_dir: str,
    dask: str | None = None,
    reuse: bool = True,
) -> int:
    """Run the team experiment; 0 if every run is done (1 some failed, 130 interrupted, 2 bad arguments).

    ``model``: ``point`` (the first-order team game) or ``sim`` (perimeter-sim in lockstep; default sizes
    :data:`~mission.experiments.teams.SIM_SIZES`, trials :data:`~mission.experiments.teams.SIM_TRIALS`);
    ``reuse`` (sim): each worker's vehicles kept between its games, or fresh ones per game.
    """
    if model not in ("point", "sim"):
        return _error(
            f"--model {model}: the team experiment runs on point (first order) or sim (perimeter-sim)"
        )
    if not reuse and model != "sim":
        return _error("--fresh-vehicles applies to --model sim (the first-order game has no vehicles)")
    sim = model == "sim"
    sizes = list(sizes) if sizes else list(teams.SIM_SIZES if sim else teams.SIZES)
    policies = list(policies) if policies is not None else list(teams.POLICIES)
    known = policy_names()
    if not policies or any(p not in known for p in policies) or len(set(policies)) != len(policies):
        return _error(f"--policies {','.join(policies)}: comma-separated, each once, from {', '.join(known)}")
    if trials is not None and trials < 1:
        return _error(f"--trials {trials}: must be >= 1")
    if workers < 1:
        return _error(f"--workers {workers}: must be >= 1")
    n_trials = trials if trials is not None else (teams.SIM_TRIALS if sim else teams.TRIALS)
    specs = teams.specs(sizes, n_trials, policies, model, reuse=reuse)
    store = ResultStore(out_dir, "teams", model, tables_period_s=TABLES_PERIOD_S)
    t0 = time.monotonic()
    try:
        ok, failed, interrupted = run_specs(specs, store, workers=workers, desc=f"teams ({model})", dask=dask)
    except DaskError as exc:
        return _error(str(exc))
    store.write_tables()
    elapsed = time.monotonic() - t0
    keys = {s.key for s in specs}
    rows = [r for r in store.rows() if r["key"] in keys]
    files = write_outputs(store, rows, policies, elapsed)
    print(
        f"teams ({model}): {ok} runs done now, {failed} failed, {len(store.done_keys() & keys)}/{len(specs)} "
        f"complete in {elapsed:.1f} s; outputs in {out_dir}: {', '.join(files)}"
    )
    if interrupted:
        print("interrupted: completed runs are saved; rerun the same command to resume", file=sys.stderr)
        return 130
    return 1 if failed else 0


SHORTFALL_COLUMNS = ["size", "trial", "seed", "policy", "captures", "guaranteed_captures", "pairs_lost",
                     "min_margin_s", "shortfall"]  # fmt: skip
COMPARISON_COLUMNS = ["size", "versus", "trials", "at_least_share", "diff_mean", "diff_std", "diff_se",
                      "higher_beyond_spread", "higher_beyond_2se"]  # fmt: skip


def write_outputs(
    store: ResultStore, rows: list[dict[str, Any]], policies: list[str], elapsed_s: float
) -> list[str]:
    """Summary, comparison and shortfall tables, the plot and ``report.md`` from the rows of this run set.

    On vehicles (``store.model == "sim"``) also ``sim_vs_point.csv`` / ``.json``, in the plot the point
    model's share on each bar, and in the report a section of its own.
    """
    out = store.dir
    table = teams.summary(rows, policies)
    versus = teams.comparison(rows, policies)
    short = [{k: r.get(k) for k in SHORTFALL_COLUMNS} for r in rows if not r.get("guarantee_met")]
    (out / "summary.json").write_text(json.dumps(table, indent=1) + "\n", encoding="utf-8")
    write_csv(out / "summary.csv", table)
    write_csv(out / "comparison.csv", versus)
    write_csv(out / "shortfalls.csv", short)
    written = [
        "results.csv",
        "results.json",
        "summary.csv",
        "summary.json",
        "comparison.csv",
        "shortfalls.csv",
    ]
    point = None
    if store.model == "sim":
        point = teams.versus_point(rows, policies)
        (out / "sim_vs_point.json").write_text(json.dumps(point, indent=1) + "\n", encoding="utf-8")
        write_csv(out / "sim_vs_point.csv", point)
        written += ["sim_vs_point.csv", "sim_vs_point.json"]
    plots = teams.plot(table, out, policies, point) if rows else []
    report = _report(store, rows, table, versus, short, point, plots, elapsed_s)
    (out / "report.md").write_text("\n".join(report), encoding="utf-8")
    return [*written, "report.md", *plots]


def _report(
    store: ResultStore,
    rows: list[dict[str, Any]],
    table: list[dict[str, Any]],
    versus: list[dict[str, Any]],
    short: list[dict[str, Any]],
    point: list[dict[str, Any]] | None,
    plots: list[str],
    elapsed_s: float,
) -> list[str]:
    """``report.md``'s lines."""
    walls = [float(r.get("wall_s") or 0.0) for r in rows]
    failed = store.rows(status="failed")
    where = "first-order team game" if point is None else "perimeter-sim in lockstep"
    lines = [
        f"# Teams: share of intruders captured against team size ({where})",
        "",
        f"{len(rows)} completed runs, {len(failed)} failed (retried on the next invocation); this invocation took "
        f"{elapsed_s:.1f} s; run wall time total {sum(walls):.1f} s. What is run and why: docs/teams.md.",
        "",
        "## Summary",
        "",
        _md_table(table, teams.SUMMARY_COLUMNS),
        "",
    ]
    if point is not None:
        lines += ["## On vehicles beside the first-order game (the same configurations)", "",
                  _md_table(point, teams.VERSUS_POINT_COLUMNS), ""]  # fmt: skip
    lines += [
        "## Matching against the other policies (paired trials)",
        "",
        _md_table(versus, COMPARISON_COLUMNS),
        "",
    ]
    lines += [f"![{p}]({p})" for p in plots] + [""]
    mine = [s for s in short if s["policy"] == "matching"]
    lines += [f"## Trials of `matching` below the guarantee: {len(mine)}", ""]
    lines += [
        f"- size {s['size']}, trial {s['trial']}: {s['captures']} captured of {s['guaranteed_captures']} "
        f"guaranteed; {s.get('shortfall') or ''}"
        for s in mine[:50]
    ] + [""]
    if failed and point is not None:  # on vehicles a run can fail (a vehicle lost): say which and why
        lines += ["## Failed runs", ""] + [f"- `{r['key']}`: {r.get('error')}" for r in failed[:20]] + [""]
    return lines
