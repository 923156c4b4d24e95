"""Games over lossy links, many seeds: how often they complete, and whether lockstep stays bit-for-bit.

    perimeter-mav bench faults realtime [--seeds 20] [--loss 0.2] [--speedup 2] [--json]
    perimeter-mav bench faults lockstep [--seeds 5] [--loss 0.05] [--json]

realtime: the R = 3 m game on two realtime perimeter-sim vehicles, each behind the fault-injecting proxy
(``perimeter_mav.link.faultproxy``) with ``--loss`` both ways and its own seed; reports the share of games that completed (reached a terminal event,
no error) and how many ended with the first-order winner. lockstep: the same game in lockstep without loss, then once per seed with ``--loss`` (plus 2 %
duplication and reordering); reports how many lossy games gave exactly the clean result.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from typing import Any

from perimeter_mav.runner.demo import play_on_links, sim_homes
from perimeter_mav.runner.processes import sim_pair
from perimeter_mav.scenario import from_mapping

SMALL = {"game": {"R_m": 3.0, "r0_over_R": 2.0}, "defender": {"takeoff_altitude_m": 2.0}}
TERMINAL = ("breach", "capture", "defender_base", "timeout")  # the game reached its end
OUTCOME = ("winner", "terminal_event", "t_final_s", "l_d_over_R", "defender_final_g_m", "intruder_final_g_m")


def _proxy(port: int, faults: list[str]) -> tuple[subprocess.Popen[str], str]:
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "perimeter_mav.link.faultproxy",
            "--target",
            f"127.0.0.1:{port}",
            "--exit-on-eof",
            *faults,
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert p.stdout is not None
    line = p.stdout.readline()
    return p, "udpout:" + line.split("listen=")[1].split()[0]


def game(
    faults_d: list[str] | None, faults_a: list[str] | None, *, lockstep: bool, speedup: float
) -> dict[str, Any]:
    """One game, each vehicle behind a proxy with its faults (None: direct)."""
    s = from_mapping(SMALL)
    d_home, a_home = sim_homes(s)
    clock = ["--lockstep"] if lockstep else ["--speedup", f"{speedup:g}"]
    common = ["--autopilot", "ardupilot", *clock]
    with sim_pair(
        ["--vehicle", "quad", "--sysid", "1", f"--home={d_home}", *common],
        ["--vehicle", "rover", "--sysid", "2", f"--home={a_home}", *common],
    ) as (d, a):
        procs = []
        d_url, a_url = d.url, a.url
        if faults_d is not None:
            p, d_url = _proxy(d.port, faults_d)
            procs.append(p)
        if faults_a is not None:
            p, a_url = _proxy(a.port, faults_a)
            procs.append(p)
        try:
            return play_on_links(s, d_url, a_url, lockstep=lockstep, log=lambda _m: None).to_json()
        finally:
            for p in procs:
                p.terminate()
                p.communicate(timeout=5)


def main(argv: list[str] | None = None) -> int:
    """Run the chosen study and print its figures."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("mode", choices=["realtime", "lockstep"])
    p.add_argument("--seeds", type=int, default=None)
    p.add_argument("--loss", type=float, default=None)
    p.add_argument("--speedup", type=float, default=2.0)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    t0 = time.monotonic()
    if args.mode == "realtime":
        seeds, loss = args.seeds or 20, 0.2 if args.loss is None else args.loss
        ok = same = 0
        details = []
        for seed in range(seeds):
            f = ["--loss", f"{loss}"]
            res = game(
                [*f, "--seed", str(2 * seed)],
                [*f, "--seed", str(2 * seed + 1)],
                lockstep=False,
                speedup=args.speedup,
            )
            done = res.get("error") is None and res["terminal_event"] in TERMINAL
            good = done and res["winner"] == res["first_order"]["winner"]
            ok += done
            same += good
            details.append(
                {
                    "seed": seed,
                    "completed": done,
                    "first_order_winner": good,
                    "terminal_event": res["terminal_event"],
                    "winner": res["winner"],
                    "error": res.get("error"),
                }
            )
            if not args.json:
                print(details[-1], flush=True)
        out = {
            "mode": "realtime",
            "loss": loss,
            "seeds": seeds,
            "completed": ok,
            "completed_share": ok / seeds,
            "first_order_winner": same,
            "other_outcomes": [d for d in details if not d["first_order_winner"]],
        }
    else:
        seeds, loss = args.seeds or 5, 0.05 if args.loss is None else args.loss
        clean = game(None, None, lockstep=True, speedup=1.0)
        same = 0
        repeats = []
        for seed in range(seeds):
            f = ["--loss", f"{loss}", "--dup", "0.02", "--reorder", "0.02"]
            res = game(
                [*f, "--seed", str(2 * seed)], [*f, "--seed", str(2 * seed + 1)], lockstep=True, speedup=1.0
            )
            identical = res.get("error") is None and all(res[k] == clean[k] for k in OUTCOME)
            same += identical
            repeats.append(res["loop"]["lockstep_repeats"])
            if not args.json:
                print(
                    {"seed": seed, "identical": identical, "repeats": repeats[-1], "error": res.get("error")},
                    flush=True,
                )
        out = {
            "mode": "lockstep",
            "loss": loss,
            "seeds": seeds,
            "identical": same,
            "lockstep_repeats": repeats,
        }
    out["wall_s"] = time.monotonic() - t0
    print(json.dumps(out) if args.json else "\n".join(f"{k}: {v}" for k, v in out.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
