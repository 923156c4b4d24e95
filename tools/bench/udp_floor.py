"""The floor under the lockstep loop on this machine: a bare UDP ping-pong between two Python processes.

    python tools/bench/udp_floor.py [--rounds N] [--gap-ms MS]

One process sends a 100-byte datagram on 127.0.0.1, the other (blocked in ``select``) echoes it. Prints the
median and p99 of the ``sendto`` call (it wakes the receiver) and of the round trip, in microseconds, as
JSON. A lockstep tick needs one such round trip to each vehicle plus the work on both sides, so these are
what no change inside perimeter-mav can go under (docs/runner.md, "Benchmarks"). ``--gap-ms`` sleeps
between rounds, as the loop does while the vehicles step (the receiver's caches go cold).
"""

from __future__ import annotations

import argparse
import json
import os
import select
import socket
import statistics
import time


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(int(q * len(ordered)), len(ordered) - 1)]


def main() -> None:
    """Run the ping-pong and print its figures."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=3000)
    p.add_argument("--gap-ms", type=float, default=0.0)
    args = p.parse_args()
    if args.rounds < 1 or args.gap_ms < 0:
        p.error("--rounds must be >= 1 and --gap-ms >= 0")
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.bind(("127.0.0.1", 0))
    b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b.bind(("127.0.0.1", 0))
    b_addr = b.getsockname()
    pid = os.fork()
    if pid == 0:  # the echo
        a.close()
        while True:
            select.select([b], [], [])
            data, addr = b.recvfrom(65535)
            if data == b"q":
                os._exit(0)
            b.sendto(data, addr)
    b.close()
    send_us: list[float] = []
    rtt_us: list[float] = []
    payload = b"x" * 100
    try:
        for _ in range(args.rounds):
            t0 = time.perf_counter()
            a.sendto(payload, b_addr)
            t1 = time.perf_counter()
            select.select([a], [], [])
            a.recvfrom(65535)
            t2 = time.perf_counter()
            send_us.append((t1 - t0) * 1e6)
            rtt_us.append((t2 - t0) * 1e6)
            if args.gap_ms:
                time.sleep(args.gap_ms / 1000.0)
    finally:
        a.sendto(b"q", b_addr)
        os.waitpid(pid, 0)
    print(
        json.dumps(
            {
                "rounds": args.rounds,
                "gap_ms": args.gap_ms,
                "sendto_us_median": statistics.median(send_us),
                "sendto_us_p99": _pct(send_us, 0.99),
                "round_trip_us_median": statistics.median(rtt_us),
                "round_trip_us_p99": _pct(rtt_us, 0.99),
            }
        )
    )


if __name__ == "__main__":
    main()
