"""How busy the machine was while a benchmark ran: CPU time stolen by the hypervisor, and busy time.

On a virtual machine the host's other guests take CPU time from ours; the kernel counts it as *steal*
(``/proc/stat``). The same code's loop figures moved by a third within hours on the 2-core VM of
2026-12-21 as the host got busier, so every benchmark reports, beside its figures:

- ``host_steal_pct``: steal time over all CPU time of the interval (0 on a quiet host or bare metal);
- ``cpu_busy_pct``: non-idle time (user, system, interrupts, steal) over all CPU time, our processes included.

Where ``/proc/stat`` cannot be read (not Linux) both are absent from the result, not made up.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

PROC_STAT = Path("/proc/stat")
#: The fields of the ``cpu`` line of /proc/stat, in order (guest times are already inside user / nice).
FIELDS = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")


def read_cpu_times(text: str | None = None) -> dict[str, int] | None:
    """The all-CPU time counters (clock ticks) of /proc/stat (or of ``text``); None if unreadable."""
    if text is None:
        try:
            text = PROC_STAT.read_text()
        except OSError:
            return None
    for line in text.splitlines():
        parts = line.split()
        if parts and parts[0] == "cpu":
            values = [int(v) for v in parts[1 : 1 + len(FIELDS)]]
            values += [0] * (len(FIELDS) - len(values))  # old kernels lack steal
            return dict(zip(FIELDS, values, strict=True))
    return None


def host_load(before: dict[str, int], after: dict[str, int]) -> dict[str, float]:
    """``host_steal_pct`` and ``cpu_busy_pct`` between two readings (empty if no time passed)."""
    delta = {k: after[k] - before[k] for k in FIELDS}
    total = sum(delta.values())
    if total <= 0:
        return {}
    idle = delta["idle"] + delta["iowait"]
    return {
        "host_steal_pct": 100.0 * delta["steal"] / total,
        "cpu_busy_pct": 100.0 * (total - idle) / total,
    }


@dataclass
class HostSampler:
    """``with HostSampler() as h: ...`` then ``h.result`` (see the module docstring)."""

    result: dict[str, float] | None = None
    _before: dict[str, int] | None = None

    def __enter__(self) -> HostSampler:
        self._before = read_cpu_times()
        return self

    def __exit__(self, *_: object) -> None:
        after = read_cpu_times()
        self.result = {} if self._before is None or after is None else host_load(self._before, after)
