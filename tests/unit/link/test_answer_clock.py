"""A request left unanswered waits by the clock the link is given: real firmware in lockstep.

On real firmware stepped by the runner (``FirmwareLockstepTimebase``) an answer can only come as the
vehicles' time passes, one period per ``keepalive``; a wait timed by the wall clock would let a different
number of periods pass in each run, depending on how fast the machine is, and the game would start at
another moment of the firmware's time. Timed by the vehicles' time, an unanswered read costs the same
periods every run, however long each one takes on the wall clock.
"""

from __future__ import annotations

import random
import time

from perimeter_mav.link.vehicle_link import VehicleLink

PERIOD_MS = 50  # (the lockstep's time is whole milliseconds)


def _unanswered_reads(udp_port: int, wall_jitter_s: float, seed: int) -> tuple[int, dict[str, float | None]]:
    link = VehicleLink(f"udpin:127.0.0.1:{udp_port}", name="nobody")  # nothing ever answers
    rng = random.Random(seed)
    t = {"sim_ms": 0, "periods": 0}

    def keepalive() -> None:  # one period of the vehicles' time, taking its own wall time
        time.sleep(rng.uniform(0.0, wall_jitter_s))
        t["sim_ms"] += PERIOD_MS
        t["periods"] += 1

    link.keepalive = keepalive
    link.answer_clock = lambda: t["sim_ms"] / 1000.0
    try:
        got = link.get_params(["NO_SUCH_PARAM"], round_s=0.25, rounds=2)
    finally:
        link.close()
    return t["periods"], got


def test_an_unanswered_read_waits_the_same_periods_however_slow_the_wall_clock(udp_port: int) -> None:
    fast, got = _unanswered_reads(udp_port, 0.0, 1)
    slow, _ = _unanswered_reads(udp_port, 0.01, 2)
    assert got == {"NO_SUCH_PARAM": None}
    # two rounds of 0.25 s of the vehicles' time: five periods each
    assert fast == slow == 10
