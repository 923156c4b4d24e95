"""Algorithms 1-3 of the paper: one step of each agent toward its breaching point, and the joint strategy.

All positions are game-frame vectors ``[x, y, z]`` in metres (:mod:`perimeter_mav.game.frames`); azimuths
in radians. Each step is a pure function.

- :func:`move_defender_eq9` is Algorithm 1 exactly as eq. (9): the point ``D'`` on the hemisphere (i) at
  *chord* distance ``dl`` from ``D`` (ii) in the plane ``OBD`` (iii), rotated back by ``psi_D``.
- :func:`move_defender_arc` is the exact great-circle step of *arc* length ``dl`` along the same plane.
- :func:`move_intruder` is Algorithm 2: a straight step of ``dl'`` toward ``B``.

Every step clamps at its goal: a defender closer to ``B`` than ``dl`` stops at ``B`` on the base instead of
overshooting below it, an intruder closer than ``dl'`` stops on the perimeter at ``B``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.game.breaching import optimal_breaching
from perimeter_mav.game.errors import GameInputError
from perimeter_mav.game.frames import norm, relative_config

FloatArray = NDArray[np.float64]


def _check_step(name: str, value: float, R: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise GameInputError(name, value, "a finite length >= 0 (metres)")
    if name == "dl" and value > 2.0 * R:
        raise GameInputError(name, value, f"<= 2R = {2.0 * R!r} (a chord of the hemisphere)")


def breaching_point(theta_abs_rad: float, R: float) -> FloatArray:
    """Game-frame position of the breaching point at absolute azimuth ``theta``."""
    return np.array([R * math.cos(theta_abs_rad), R * math.sin(theta_abs_rad), 0.0])


def move_defender_eq9(psi_d: float, phi_d: float, theta_star: float, R: float, dl: float) -> FloatArray:
    """Algorithm 1 (MoveDefender) with eq. (9); ``theta_star`` is the breaching point's absolute azimuth.

    Returns ``D'`` in the game frame. If the chord from ``D`` to ``B`` is at most ``dl``, returns ``B``.
    At the antipode of ``B`` on the base (no unique plane ``OBD``) the step goes along the base circle.
    """
    _check_step("dl", dl, R)
    theta = theta_star - psi_d  # line 2
    cphi, sphi = math.cos(phi_d), math.sin(phi_d)
    ct, st = math.cos(theta), math.sin(theta)
    # chord |DB|^2 / R^2 = 2 - 2 cos(gamma), cos(gamma) = cos(phi) cos(theta)
    chord = R * math.sqrt(max(2.0 - 2.0 * cphi * ct, 0.0))
    if chord <= dl:
        return breaching_point(theta_star, R)
    denom = st * st + ct * ct * sphi * sphi  # 1 - cos^2(phi) cos^2(theta)
    if denom <= 0.0:
        # D and B antipodal on the base: every vertical plane through them qualifies; stay on the base.
        st, denom = 1.0, 1.0
    T = math.sqrt((4.0 * R * R - dl * dl) / denom)
    x = R * cphi - dl * dl * cphi / (2.0 * R) + dl * sphi * sphi * ct / (2.0 * R) * T  # eq. (9)
    y = dl * st / (2.0 * R) * T
    z = R * sphi - dl * dl * sphi / (2.0 * R) - dl * sphi * ct * cphi / (2.0 * R) * T
    cpsi, spsi = math.cos(psi_d), math.sin(psi_d)
    return np.array([x * cpsi - y * spsi, x * spsi + y * cpsi, max(z, 0.0)])  # lines 4-5


def move_defender_arc(
    defender_pos_g_m: FloatArray, target_pos_g_m: FloatArray, R: float, dl: float
) -> FloatArray:
    """Exact great-circle step of arc length ``dl`` from ``D`` toward ``B`` on the sphere of radius ``R``.

    Both points are projected onto the sphere first. Stops at ``B`` if the remaining arc is at most ``dl``.
    """
    _check_step("dl_arc", dl, R)
    d = np.asarray(defender_pos_g_m, dtype=float)
    b = np.asarray(target_pos_g_m, dtype=float)
    d_hat = d / norm(d)
    b_hat = b / norm(b)
    cos_g = float(d_hat.dot(b_hat))
    perp = b_hat - cos_g * d_hat
    sin_g = norm(perp)
    gamma = math.atan2(sin_g, cos_g)
    if R * gamma <= dl:
        goal: FloatArray = R * b_hat
        return goal
    if sin_g < 1e-15:
        # Antipodal: move along the base circle (counter-clockwise).
        perp = np.array([-d_hat[1], d_hat[0], 0.0])
        sin_g = norm(perp) or 1.0
    t_hat = perp / sin_g
    delta = dl / R
    out: FloatArray = R * (math.cos(delta) * d_hat + math.sin(delta) * t_hat)
    out[2] = max(out[2], 0.0)
    return out


def move_intruder(intruder_pos_g_m: FloatArray, theta_star: float, R: float, dl_prime: float) -> FloatArray:
    """Algorithm 2 (MoveIntruder): a straight step of ``dl'`` toward ``B``, clamped at ``B``."""
    if not (math.isfinite(dl_prime) and dl_prime >= 0.0):
        raise GameInputError("dl_prime", dl_prime, "a finite length >= 0 (metres)")
    a = np.array([float(intruder_pos_g_m[0]), float(intruder_pos_g_m[1]), 0.0])
    b = breaching_point(theta_star, R)
    length = float(math.hypot(b[0] - a[0], b[1] - a[1]))  # line 4: l
    if length <= dl_prime:
        return b
    out: FloatArray = a + (b - a) * (dl_prime / length)  # lines 5-6
    return out


@dataclass(frozen=True, slots=True)
class StrategyCommands:
    """Output of Algorithm 3: each agent's commanded point and the breaching point used."""

    defender_cmd_g_m: FloatArray
    intruder_cmd_g_m: FloatArray
    theta_star_abs_rad: float | None  # None when the game is already decided (no breaching point)


def strategy_step(
    defender_pos_g_m: FloatArray,
    intruder_pos_g_m: FloatArray,
    *,
    R: float,
    nu: float,
    dl: float,
    dl_prime: float,
    exact_arc: bool = False,
) -> StrategyCommands:
    """Algorithm 3 as a pure function: both agents' positions in, each agent's commanded point out.

    If the defender is on the base at the intruder's azimuth (``phi_D = 0`` and ``psi = 0``) nothing
    moves. ``exact_arc`` uses the great-circle step instead of eq. (9).
    """
    cfg = relative_config(defender_pos_g_m, intruder_pos_g_m)  # line 1
    if not (cfg.phi_rad > 0.0 or abs(cfg.psi_rad) > 0.0):  # line 2
        return StrategyCommands(
            np.asarray(defender_pos_g_m, dtype=float).copy(),
            np.asarray(intruder_pos_g_m, dtype=float).copy(),
            None,
        )
    theta_rel, _ = optimal_breaching(cfg.psi_rad, cfg.phi_rad, cfg.r_m, R, nu)  # line 3
    theta_abs = cfg.psi_defender_rad + theta_rel
    if exact_arc:
        d_cmd = move_defender_arc(defender_pos_g_m, breaching_point(theta_abs, R), R, dl)
    else:
        d_cmd = move_defender_eq9(cfg.psi_defender_rad, cfg.phi_rad, theta_abs, R, dl)  # line 5
    a_cmd = move_intruder(intruder_pos_g_m, theta_abs, R, dl_prime)  # line 7
    return StrategyCommands(d_cmd, a_cmd, theta_abs)
