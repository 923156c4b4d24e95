"""Real firmware on perimeter-sim's physics: the demo K times, its spread of l_d/R and its real-time factor.

    perimeter-mav bench firmware --sitl ardupilot|px4 [--sitl-dir PATH] [--runs 5] [--physics perimeter-sim|sitl]
                                 [--speedup X] [--out DIR] [--json]

Each run is ``perimeter-mav demo --sitl S --sitl-dir PATH --physics perimeter-sim --json J`` in its own process
(as a user runs it: fresh physics processes and firmware each time), one after the other. Reported: each
run's outcome (winner, terminal event, t_final_s, l_d_over_R), the game loop's real-time factor (game time over
the game loop's wall time, ``loop.realtime_factor`` of the result) and the whole command's wall time (start,
the firmware's boot to its EKF's GPS fix, take-off, the game); over the runs, the spread of l_d/R (max - min),
whether every run gave the same outcome bit for bit, the median real-time factor, and how busy the machine
was (``os.getloadavg`` before and after, ``cpu_busy_pct`` / ``host_steal_pct``: mission/bench/host.py).
With ``--out DIR`` each run's result and log and the whole summary (``summary.json``) stay there.
``--physics sitl`` runs the same demo on the stack's own physics (realtime at ``--speedup``, default 1): the
reference the fidelity figure of docs/firmware-physics.md compares with.

``--sitl-dir`` defaults to PMAV_ARDUPILOT_SITL / PMAV_PX4_SITL, as for the demo.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mission.bench.host import HostSampler

SITL_ENV = {"ardupilot": "PMAV_ARDUPILOT_SITL", "px4": "PMAV_PX4_SITL"}
OUTCOME = ("winner", "terminal_event", "t_final_s", "l_d_over_R")


def parse_args(argv: Sequence[str] | None, environ: dict[str, str] | None = None) -> argparse.Namespace:
    """The options, checked: bad ones end with one line and exit code 2 (argparse's ``error``)."""
    p = argparse.ArgumentParser(prog="perimeter-mav bench firmware", description=__doc__.split("\n\n")[0])
    p.add_argument("--sitl", choices=sorted(SITL_ENV), required=True, help="the firmware")
    p.add_argument("--sitl-dir", help="the built source tree (default PMAV_ARDUPILOT_SITL / PMAV_PX4_SITL)")
    p.add_argument("--runs", type=int, default=5, help="demo games, one after the other (default 5, >= 2)")
    p.add_argument(
        "--physics",
        choices=["perimeter-sim", "sitl"],
        default="perimeter-sim",
        help="perimeter-sim's physics in lockstep (default) or the stack's own in realtime",
    )
    p.add_argument("--speedup", type=float, help="with --physics sitl: the stack's speedup (default 1)")
    p.add_argument("--out", type=Path, help="keep each run's result JSON and log here (default: discarded)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    env = os.environ if environ is None else environ
    args.sitl_dir = args.sitl_dir or env.get(SITL_ENV[args.sitl])
    if not args.sitl_dir:
        p.error(
            f"--sitl {args.sitl} needs --sitl-dir PATH (the source tree you built) or {SITL_ENV[args.sitl]}"
        )
    if not Path(args.sitl_dir).is_dir():
        p.error(f"--sitl-dir {args.sitl_dir}: not a directory")
    if args.runs < 2:
        p.error(f"--runs {args.runs}: must be >= 2 (a spread needs two runs)")
    if args.speedup is not None and args.physics != "sitl":
        p.error("--speedup applies to --physics sitl (perimeter-sim's physics runs in lockstep)")
    if args.speedup is not None and not args.speedup > 0:
        p.error(f"--speedup {args.speedup}: must be > 0")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        p.error(f"--out {args.out}: not a directory")
    return args


def demo_argv(args: argparse.Namespace, json_path: Path) -> list[str]:
    """The demo's command line for one run (``perimeter-mav`` is ``python -m perimeter_mav.cli``)."""
    argv = [
        sys.executable,
        "-m",
        "perimeter_mav.cli",
        "demo",
        "--sitl",
        args.sitl,
        "--sitl-dir",
        str(args.sitl_dir),
    ]
    if args.physics == "perimeter-sim":
        argv += ["--physics", "perimeter-sim"]
    elif args.speedup is not None:
        argv += ["--speedup", f"{args.speedup:g}"]
    return [*argv, "--json", str(json_path)]


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Over the runs' records (:func:`_one_run`): spread of l_d/R, bit-for-bit outcome, medians."""
    ok = [r for r in runs if r.get("error") is None and r.get("l_d_over_R") is not None]
    out: dict[str, Any] = {"runs": len(runs), "runs_ok": len(ok)}
    if not ok:
        return out
    ld = [float(r["l_d_over_R"]) for r in ok]
    rtf = [float(r["loop_realtime_factor"]) for r in ok if r.get("loop_realtime_factor") is not None]
    out.update(
        l_d_over_R=ld,
        l_d_over_R_median=statistics.median(ld),
        l_d_over_R_spread=max(ld) - min(ld),
        identical_outcomes=all(all(r[k] == ok[0][k] for k in OUTCOME) for r in ok),
        loop_realtime_factor_median=statistics.median(rtf) if rtf else None,
        loop_realtime_factor_min=min(rtf) if rtf else None,
        command_wall_s_median=statistics.median(float(r["command_wall_s"]) for r in ok),
    )
    return out


def _one_run(args: argparse.Namespace, k: int, out_dir: Path) -> dict[str, Any]:
    """One demo in its own process: its outcome, loop figures, wall time and the machine's load around it."""
    json_path = out_dir / f"run{k}.json"
    load_before = os.getloadavg()[0]
    t0 = time.monotonic()
    with HostSampler() as host, open(out_dir / f"run{k}.log", "w") as log:
        rc = subprocess.run(
            demo_argv(args, json_path), stdout=log, stderr=subprocess.STDOUT, check=False
        ).returncode
    wall_s = time.monotonic() - t0
    rec: dict[str, Any] = {"run": k, "command_wall_s": wall_s, "load1_before": load_before}
    rec["load1_after"] = os.getloadavg()[0]
    rec.update(host.result or {})
    if not json_path.is_file():
        return {**rec, "error": f"the demo exited {rc} without a result (log: {out_dir / f'run{k}.log'})"}
    res = json.loads(json_path.read_text())
    loop = res.get("loop") or {}
    rec.update({key: res.get(key) for key in OUTCOME})
    rec.update(
        error=res.get("error"),
        loop_realtime_factor=loop.get("realtime_factor"),
        loop_wall_s=loop.get("wall_s"),
        ticks=loop.get("ticks"),
        lockstep_repeats=loop.get("lockstep_repeats"),
    )
    return rec


def main(argv: Sequence[str] | None = None) -> int:
    """Run the games one after the other and print the figures."""
    args = parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="perimeter-bench-firmware-") as tmp:
        out_dir = args.out or Path(tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        runs = []
        for k in range(args.runs):
            runs.append(_one_run(args, k, out_dir))
            if not args.json:
                print({key: runs[-1].get(key) for key in ("run", *OUTCOME[1:], "loop_realtime_factor",
                                                           "command_wall_s", "load1_before", "error")}, flush=True)  # fmt: skip
    summary = {"sitl": args.sitl, "physics": args.physics, "speedup": args.speedup, **summarise(runs)}
    summary["per_run"] = runs
    if args.out is not None:
        (args.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    if args.json:
        print(json.dumps(summary))
    else:
        for key, value in summary.items():
            if key != "per_run":
                print(f"{key}: {value:.4g}" if isinstance(value, float) else f"{key}: {value}")
    return 0 if summary["runs_ok"] == summary["runs"] else 1


if __name__ == "__main__":
    sys.exit(main())
