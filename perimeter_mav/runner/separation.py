"""Defenders share the sky: a minimum distance between any two of them, kept by their commands.

The first-order team game lets defenders pass through each other; vehicles must not. The rule, applied to the
defenders' commanded velocities every tick before they go out (:func:`deconflict`):

- for every pair of defenders ``i, j`` at distance ``d`` with unit direction ``e`` from ``i`` to ``j``, the
  speed at which they close, ``c = (v_i - v_j) . e``, may be at most ``(d - d_keep) / horizon_s``: at that
  rate they can only reach ``d_keep`` after ``horizon_s``, never cross it (and inside ``d_keep`` the allowed
  rate is negative: they must open the gap); ``d_keep`` is the minimum distance plus a margin for the
  vehicles' lag behind their commands;
- an excess closing speed is taken off both commands equally, along ``e`` projected onto each defender's
  tangent plane of the hemisphere (both stay on their surface; the runner's radial pull is added after),
  and given back to each as a sidestep to its own right (seen from above the dome, heading for the other):
  the sidestep is perpendicular to ``e``, so it closes nothing, and it keeps a head-on pair from stopping
  nose to nose: both veer right, go round each other and carry on (the way ships keep right); a defender
  on the floor above the base (a team game's, :class:`~perimeter_mav.runner.actuation.OnHemisphere`)
  cannot go lower, so it yields along the base;
- a defender that is capturing goes first (:func:`capturing`: low above the base, at most twice the base
  tolerance in a team game, against an intruder it can capture): it keeps its command and the other of
  the pair takes the whole excess off its own (slowing and sidestepping twice as much). A capture is
  decided on the base, and a defender that yields there gives up the capture it had in hand, while the
  one above is still a descent away from any capture of its own. When both of a pair are capturing (or neither) they share as above;
  when the one that must give way cannot (its tangent directions hold less than ``MIN_YIELD_GAIN`` of
  ``e``: on the floor right below the other) they share too;
- pairs farther apart than ``d_min + 2 v_max horizon_s`` cannot close the gap within the horizon and are
  skipped; the pairs are visited in a fixed order, ``passes`` times over, so the result is deterministic.

Altitude layering (each defender on its own shell) was the alternative; it keeps two defenders apart by
construction but moves every defender but one off the game's hemisphere by a multiple of the layer, a
distortion that grows with the team. Deconfliction changes nothing while the defenders are apart, which is
almost always, and costs the pair only the time it yields.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

FLOOR_BAND_M = 0.05  # a defender this close above the floor is on it (it yields along the base)
#: the one of a pair without priority gives up the whole excess only if its tangent directions hold at
#: least this much of the unit line between them (its gain, ``t . e``); otherwise the pair shares
MIN_YIELD_GAIN = 0.25


@dataclass(frozen=True, slots=True)
class SeparationRule:
    """The minimum distance between defenders (m) and how early the runner acts on it."""

    min_distance_m: float = 2.0
    #: the commands keep this much more than the minimum: a vehicle follows its command with a lag (a
    #: quadrotor's velocity loop, ~0.2-0.3 s at 1 m/s here), so the gap it keeps is a little less than the
    #: commanded one
    margin_m: float = 1.0
    horizon_s: float = 1.0  # the closing speed allowed is (d - d_min - margin) / horizon_s
    passes: int = 3  # Gauss-Seidel passes over the pairs (several neighbours at once)

    def __post_init__(self) -> None:
        """Validate, naming the field."""
        for name in ("min_distance_m", "horizon_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"separation {name} = {v!r}: accepted a finite number > 0")
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0.0):
            raise ValueError(f"separation margin_m = {self.margin_m!r}: accepted a finite number >= 0")
        if not (isinstance(self.passes, int) and self.passes >= 1):
            raise ValueError(f"separation passes = {self.passes!r}: accepted an integer >= 1")

    @property
    def keep_m(self) -> float:
        """The gap the commands keep: the minimum plus the margin."""
        return self.min_distance_m + self.margin_m


def _tangent(v: FloatArray, pos: FloatArray, on_floor: bool) -> FloatArray:
    """``v`` in the directions a defender at ``pos`` can move.

    The sphere's tangent plane there, or, on the floor (it cannot go lower), the base circle's horizontal
    tangent.
    """
    vx, vy, vz = float(v[0]), float(v[1]), 0.0 if on_floor else float(v[2])
    rx, ry, rz = float(pos[0]), float(pos[1]), 0.0 if on_floor else float(pos[2])
    r2 = rx * rx + ry * ry + rz * rz
    if r2 <= 0.0:
        return np.array([vx, vy, vz])
    f = (vx * rx + vy * ry + vz * rz) / r2
    return np.array([vx - f * rx, vy - f * ry, vz - f * rz])


def _right_of(heading: FloatArray, pos: FloatArray, on_floor: bool) -> FloatArray:
    """The direction to the right of ``heading`` (seen from outside the dome, from above on the floor)."""
    hx, hy, hz = float(heading[0]), float(heading[1]), float(heading[2])
    if on_floor:
        return np.array([hy, -hx, 0.0])  # heading x up, up = +z
    r = math.sqrt(float(pos.dot(pos)))
    ux, uy, uz = float(pos[0]) / r, float(pos[1]) / r, float(pos[2]) / r
    return np.array([hy * uz - hz * uy, hz * ux - hx * uz, hx * uy - hy * ux])


def _first(first: Sequence[bool] | None, i: int, j: int, gain_i: float, gain_j: float) -> int | None:
    """The one of the pair ``i, j`` that keeps its command, or None: they share (module docstring).

    Only one of them may be first, and the other must be able to give up the whole excess: its tangent
    directions must hold a fair part of the line between them (``MIN_YIELD_GAIN``).
    """
    if first is None or first[i] == first[j]:
        return None
    if first[i]:
        return i if gain_j >= MIN_YIELD_GAIN else None
    return j if gain_i >= MIN_YIELD_GAIN else None


def capturing(
    pos_g_m: FloatArray,
    target: Sequence[int | None],
    *,
    low_m: float,
    can_capture: NDArray[np.bool_] | None = None,
) -> list[bool]:
    """Which defenders go first in :func:`deconflict` (module docstring).

    A defender at most ``low_m`` above the ground against an intruder it can capture (``target[i]`` not
    None, and ``can_capture[i, target[i]]`` if given).
    """
    return [
        k is not None and float(p[2]) <= low_m and (can_capture is None or bool(can_capture[i, k]))
        for i, (p, k) in enumerate(zip(pos_g_m, target, strict=True))
    ]


@functools.lru_cache(maxsize=32)
def upper_pairs(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``np.triu_indices(n, 1)``: every pair ``i < j`` of ``n``, row by row (kept: numpy builds it in 20 us)."""
    rows, cols = np.triu_indices(n, 1)
    rows.flags.writeable = cols.flags.writeable = False
    return rows, cols


def pair_distances(pos_g_m: FloatArray) -> FloatArray:
    """(N, N) distances between every two of the positions (m)."""
    diff = pos_g_m[:, None, :] - pos_g_m[None, :, :]
    out: FloatArray = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    return out


def deconflict(
    pos_g_m: FloatArray,
    vel_g_mps: FloatArray,
    rule: SeparationRule,
    *,
    floor_m: float | None = None,
    distances_m: FloatArray | None = None,
    first: Sequence[bool] | None = None,
) -> tuple[FloatArray, list[tuple[int, int]]]:
    """The defenders' velocities with the rule applied, and the pairs it acted on (module docstring).

    ``pos_g_m``, ``vel_g_mps``: (N, 3) in the game frame. ``floor_m``: the defenders fly no lower (a team
    game's floor); one there moves only along the base, so it yields along the base. ``distances_m``: the
    positions' :func:`pair_distances`, if the caller has them. ``first``: per defender, whether it goes first
    (:func:`capturing`); None: every pair shares. Returns new arrays; the inputs are not changed.
    """
    n = len(pos_g_m)
    vel = np.array(vel_g_mps, dtype=float, copy=True)
    acted: list[tuple[int, int]] = []
    if n < 2:
        return vel, acted
    # the fastest speed: np.linalg.norm's own sum of squares, the root taken once (it is monotonic)
    v_max = max(math.sqrt(float((vel * vel).sum(axis=1).max())), 1e-9)
    reach = rule.keep_m + 2.0 * v_max * rule.horizon_s
    dist = pair_distances(pos_g_m) if distances_m is None else distances_m
    rows, cols = upper_pairs(n)
    pair_m = dist[rows, cols]
    near = [(int(rows[k]), int(cols[k])) for k in np.flatnonzero(pair_m < reach) if pair_m[k] > 1e-9]
    if not near:  # the common case: every pair too far apart to close the gap within the horizon
        return vel, acted
    low = [floor_m is not None and float(p[2]) <= floor_m + FLOOR_BAND_M for p in pos_g_m]
    pairs = []
    for i, j in near:
        d = float(dist[i, j])
        e = (pos_g_m[j] - pos_g_m[i]) / d
        ti, tj = _tangent(e, pos_g_m[i], low[i]), _tangent(e, pos_g_m[j], low[j])
        gain_i, gain_j = float(ti.dot(e)), float(tj.dot(e))  # how much of e each can give up
        side_i, side_j = _right_of(ti, pos_g_m[i], low[i]) - ti, tj + _right_of(-tj, pos_g_m[j], low[j])
        keeps = _first(first, i, j, gain_i, gain_j)
        if keeps == i:  # i keeps its command, j gives up the whole excess
            gain_i, side_i = 0.0, np.zeros(3)
        elif keeps == j:
            gain_j, side_j = 0.0, np.zeros(3)
        gain = gain_i + gain_j  # sharing: each gives up half, along its own tangent plane
        if gain > 1e-9:
            pairs.append((i, j, e, (d - rule.keep_m) / rule.horizon_s, gain, side_i, side_j))
    for _ in range(rule.passes):
        changed = False
        for i, j, e, allowed, gain, side_i, side_j in pairs:
            excess = float((vel[i] - vel[j]).dot(e)) - allowed
            if excess <= 1e-12:
                continue
            k = excess / gain  # i slows toward j and sidesteps right, j likewise away from i
            vel[i] += k * side_i
            vel[j] += k * side_j
            changed = True
            if (i, j) not in acted:
                acted.append((i, j))
        if not changed:
            break
    return vel, acted
