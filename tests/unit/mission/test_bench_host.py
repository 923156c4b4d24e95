"""The benchmarks' host-contention figures (mission/bench/host.py) against /proc/stat arithmetic."""

from __future__ import annotations

import os
import time

import pytest

from mission.bench.host import FIELDS, HostSampler, host_load, read_cpu_times

BEFORE = "cpu  1000 10 200 5000 40 0 30 100 0 0\ncpu0 500 5 100 2500 20 0 15 50 0 0\nintr 1 2 3\n"
AFTER = "cpu  1600 10 300 5600 60 0 40 400 0 0\ncpu0 800 5 150 2800 30 0 20 200 0 0\nintr 1 2 3\n"


def test_shares_are_the_deltas_over_all_cpu_time() -> None:
    before, after = read_cpu_times(BEFORE), read_cpu_times(AFTER)
    assert before is not None and after is not None
    assert before == dict(zip(FIELDS, (1000, 10, 200, 5000, 40, 0, 30, 100), strict=True))
    # deltas: user 600, system 100, idle 600, iowait 20, softirq 10, steal 300 -> total 1630
    load = host_load(before, after)
    assert load["host_steal_pct"] == pytest.approx(100.0 * 300 / 1630)
    assert load["cpu_busy_pct"] == pytest.approx(100.0 * (1630 - 620) / 1630)


def test_a_kernel_without_steal_reads_as_zero_steal() -> None:
    old = read_cpu_times("cpu  1 2 3 4 5 6 7\n")
    assert old is not None and old["steal"] == 0


def test_no_time_passed_gives_no_figures_and_unreadable_text_gives_none() -> None:
    t = read_cpu_times(BEFORE)
    assert t is not None and host_load(t, t) == {}
    assert read_cpu_times("intr 1 2 3\n") is None


@pytest.mark.skipif(not os.path.exists("/proc/stat"), reason="no /proc/stat on this system")
def test_sampler_sees_this_process_keep_a_cpu_busy() -> None:
    with HostSampler() as h:
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            pass
    assert h.result is not None
    busy = h.result["cpu_busy_pct"]
    # one core of os.cpu_count() spun for the whole interval (others may be busy too, never idle ours)
    assert 100.0 / (os.cpu_count() or 1) * 0.8 <= busy <= 100.0
    assert 0.0 <= h.result["host_steal_pct"] <= busy
