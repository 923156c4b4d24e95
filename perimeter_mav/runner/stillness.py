"""Whether vehicles are still, judged by their positions (for estimators whose velocity is too noisy).

Used where the runners wait for a vehicle to settle (the game's start points, the identification's hover
point): the reported velocity is the first test, but PX4 SIH's velocity estimate spikes above 0.1 m/s while
it hovers, so a vehicle is also still when, over the last ``span_s``, every sample was inside its tolerance
and no position moved faster than ``speed_mps`` on average.
"""

from __future__ import annotations

import collections
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class PositionStillness:
    """The samples of the last ``span_s`` and the verdict on them (see the module docstring)."""

    def __init__(self, span_s: float, speed_mps: float) -> None:
        self.span_s = span_s
        self.speed_mps = speed_mps
        self._samples: collections.deque[tuple[float, Sequence[FloatArray], bool]] = collections.deque()

    def still(self, t_s: float, positions: Sequence[FloatArray], inside: bool) -> bool:
        """Add the sample at ``t_s``; True when the last ``span_s`` show a still vehicle.

        Still: the window spans at least 90 % of ``span_s``, every sample in it was ``inside``, and each
        position moved less than ``speed_mps`` times the span since the window's oldest sample.
        """
        samples = self._samples
        samples.append((t_s, positions, inside))
        while samples and t_s - samples[0][0] > self.span_s:
            samples.popleft()
        t_w, oldest, _ = samples[0]
        span = t_s - t_w
        return (
            span >= 0.9 * self.span_s
            and all(ok for *_, ok in samples)
            and all(
                float(np.linalg.norm(p - q)) < self.speed_mps * span
                for p, q in zip(positions, oldest, strict=True)
            )
        )
