"""``perimeter-mav``: the command line.

Every user error is one line on stderr and exit code 2; no tracebacks.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import NoReturn

from perimeter_mav.game.errors import GameInputError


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
    if args.what == "solver":
        from perimeter_mav.bench.solver import run

        result = run()
        if args.json:
            print(json.dumps(result))
        else:
            print(f"scalar solve: {result['scalar_solve_us']:.2f} us median per configuration")
            print(
                f"vectorised solve: {result['vector_solve_ns']:.1f} ns per configuration "
                f"(median of 5 runs over {int(result['vector_configs'])} random configurations)"
            )
        return 0
    raise CliError(f"perimeter-mav bench: unknown benchmark {args.what!r}")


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

    bench = sub.add_parser("bench", help="benchmarks", allow_abbrev=False)
    bench.add_argument("what", choices=["solver"], help="what to measure")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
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
    except KeyboardInterrupt:
        print("perimeter-mav: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
