"""The cross-feedback loop's measurements, tick by tick, and their summary in the result."""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.records import LinkSummary, LoopSummary


def median_or_none(values: list[float]) -> float | None:
    """The median, or None for no values."""
    return statistics.median(values) if values else None


@dataclass(slots=True)
class LoopStats:
    """Per-tick measurements of the cross-feedback loop."""

    ticks: int = 0
    latency_us: list[float] = field(default_factory=list)  # newer state's arrival -> last setpoint sent
    state_age_ms: list[float] = field(default_factory=list)  # age of the older state, on the vehicle clock
    skew_ms: list[float] = field(default_factory=list)  # |t_vehicle_D - t_vehicle_A| of the pair
    wall_start_s: float = 0.0
    wall_end_s: float = 0.0
    t_game_s: float = 0.0
    lockstep_repeats: int = 0
    state_to_decide_us: list[float] = field(default_factory=list)  # newer state's arrival -> deciding
    decide_us: list[float] = field(default_factory=list)  # both strategies, setpoints encoded
    send_us: list[float] = field(default_factory=list)  # deciding done -> last setpoint sent
    cpu_start_s: float = 0.0  # time.process_time() at the game's start and end
    cpu_end_s: float = 0.0
    connected_wall_s: float = 0.0  # time.monotonic() once every vehicle is connected (the start procedure's)
    bytes_at_start: dict[str, tuple[int, int]] = field(default_factory=dict)  # link name -> (tx, rx) bytes

    def start(self, links: Sequence[VehicleLink]) -> None:
        """The game starts now: its wall and CPU clocks, and every link's byte counts."""
        self.wall_start_s = time.monotonic()
        self.cpu_start_s = time.process_time()
        self.bytes_at_start = {link.name: (link.counters.tx_bytes, link.counters.rx_bytes) for link in links}

    def bytes_per_s(self, link: VehicleLink) -> tuple[float | None, float | None]:
        """Bytes per second sent and received on ``link`` over the game's wall time (None: no game)."""
        start = self.bytes_at_start.get(link.name)
        wall = self.wall_end_s - self.wall_start_s
        if start is None or not self.wall_start_s or wall <= 0:
            return None, None
        c = link.counters
        return (c.tx_bytes - start[0]) / wall, (c.rx_bytes - start[1]) / wall

    def summary(self) -> LoopSummary:
        """The loop statistics of the result."""
        wall = max(self.wall_end_s - self.wall_start_s, 1e-9) if self.wall_start_s else 0.0

        def pct(values: list[float], q: float) -> float | None:
            if not values:
                return None
            return float(np.percentile(values, q))

        return LoopSummary(
            ticks=self.ticks,
            rate_hz=self.ticks / wall if self.ticks and wall else 0.0,
            wall_s=wall,
            realtime_factor=self.t_game_s / wall if self.ticks and wall else None,
            decision_latency_us_median=median_or_none(self.latency_us),
            decision_latency_us_p99=pct(self.latency_us, 99),
            setpoint_age_ms_median=median_or_none(self.state_age_ms),
            setpoint_age_ms_max=max(self.state_age_ms) if self.state_age_ms else None,
            state_skew_ms_max=max(self.skew_ms) if self.skew_ms else None,
            lockstep_repeats=self.lockstep_repeats,
            state_to_decision_us_median=median_or_none(self.state_to_decide_us),
            decision_compute_us_median=median_or_none(self.decide_us),
            send_us_median=median_or_none(self.send_us),
            runner_cpu_ms_per_tick=(
                1e3 * (self.cpu_end_s - self.cpu_start_s) / self.ticks
                if self.ticks and self.cpu_end_s
                else None
            ),
            start_s=self.wall_start_s - self.connected_wall_s
            if self.wall_start_s and self.connected_wall_s
            else None,
        )


def link_summary(link: VehicleLink, stats: LoopStats | None = None) -> LinkSummary:
    """What went over one link: counts of messages, drops, repeats, bytes; the clock estimate.

    With the loop's ``stats``, the bytes per second each way over the game's wall time.
    """
    c = link.counters
    rtt = link.clock_sync.rtt_s
    tx_bps, rx_bps = (None, None) if stats is None else stats.bytes_per_s(link)
    return LinkSummary(
        endpoint=str(link.endpoint),
        rx_messages=c.rx_messages,
        rx_bad=c.rx_bad,
        rx_bad_signature=c.rx_bad_signature,
        rx_duplicate=c.rx_duplicate,
        rx_stale_position=c.rx_stale_position,
        tx_messages=c.tx_messages,
        timesync_rtt_ms=None if rtt is None else rtt * 1e3,
        clock_rate=link.clock_sync.rate() if link.clock_sync.ready else None,
        tx_bytes=c.tx_bytes,
        rx_bytes=c.rx_bytes,
        tx_Bps=tx_bps,
        rx_Bps=rx_bps,
    )
