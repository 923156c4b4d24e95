"""Optimal breaching point, target times and payoff of the hemisphere game (paper, sections II-III).

Conventions are those of :mod:`perimeter_mav.game.frames`: ``psi`` is the intruder's azimuth relative to the
defender's, ``phi`` the defender's elevation, ``r`` the intruder's distance from the centre, ``R`` the
hemisphere's radius, ``nu = v_A / v_D`` the speed ratio. Lengths in metres, angles in radians, times in
seconds. The returned breaching angle ``theta`` is measured from the defender's azimuth with the sign of
``psi``; ``beta`` is the approach angle between ``A - B`` and the base circle's tangent at ``B``.

The solver returns the point the intruder truly prefers: the *global* maximiser of the payoff
``p = tau_D - tau_A`` (eq. (3)) over the arc of the base circle the intruder can reach in a straight line
without crossing the dome (``|theta - psi| <= acos(R / r)``), which satisfies eqs. (1) and (4) wherever it is
interior. Special cases:

- ``psi < 0``: mirror image of ``-psi``.
- ``psi = 0`` (dispersal surface): ``theta = 0`` solves the equations but is a payoff *minimum* when
  ``nu cot(phi) > r / (r - R)``; then two symmetric maxima ``+-theta`` exist, ``+theta`` is returned and
  ``dispersal`` is true. Otherwise ``theta = 0`` (straight in) is the maximiser.
- ``phi = pi/2`` (defender at the top): every breaching point is equally far for it, ``theta = psi``.
- ``phi = 0`` (defender on the base): the planar result ``beta = acos(nu)``.
- ``theta`` never passes the antipode of the defender (``|theta| <= pi``); where the equations' root would,
  the antipode itself is the maximiser.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from perimeter_mav.game import _kernels
from perimeter_mav.game.errors import GameInputError
from perimeter_mav.game.frames import wrap_angle

FloatArray = NDArray[np.float64]

_HALF_PI = 0.5 * math.pi
_PARALLEL_MIN = 20_000  # below this, thread start-up costs more than it saves


@dataclass(frozen=True, slots=True)
class BreachingSolution:
    """The optimal breaching point of one configuration and what it implies."""

    theta_rad: float  # breaching angle from the defender's azimuth, sign of psi
    beta_rad: float  # approach angle, [0, pi/2]
    tau_defender_s: float  # defender's great-circle time to B at v_D
    tau_intruder_s: float  # intruder's straight-line time to B at v_A
    payoff_s: float  # tau_defender - tau_intruder (> 0: the intruder gets there first)
    dispersal: bool  # psi == 0 with two symmetric maxima; -theta is equally optimal


def _check_finite(name: str, value: float) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise GameInputError(name, value, "a finite real number")
    v = float(value)
    if not math.isfinite(v):
        raise GameInputError(name, value, "a finite real number")
    return v


def validate_config(psi: float, phi: float, r: float, R: float, nu: float) -> tuple[float, ...]:
    """Check one configuration; returns ``(psi wrapped, phi, r, R, nu)`` as floats.

    Raises :class:`GameInputError` naming the argument and the accepted range.
    """
    # the common case, every tick of a game: five finite floats (a sum of them is finite only then, or on an
    # overflow, which the checks one by one then sort out)
    if not (
        type(psi) is type(phi) is type(r) is type(R) is type(nu) is float
        and math.isfinite(psi + phi + r + R + nu)
    ):
        psi = _check_finite("psi", psi)
        phi = _check_finite("phi", phi)
        r = _check_finite("r", r)
        R = _check_finite("R", R)
        nu = _check_finite("nu", nu)
    if R <= 0.0:
        raise GameInputError("R", R, "> 0 (metres)")
    if not r > R:
        raise GameInputError("r", r, f"> R = {R!r} (the intruder starts outside the hemisphere)")
    if not 0.0 < nu <= 1.0:
        raise GameInputError("nu", nu, "in (0, 1] (nu = v_A / v_D; a faster intruder always wins)")
    if not 0.0 <= phi <= _HALF_PI:
        raise GameInputError("phi", phi, "in [0, pi/2] (the defender's elevation on the hemisphere)")
    return wrap_angle(psi), phi, r, R, nu


def optimal_breaching(psi: float, phi: float, r: float, R: float, nu: float) -> tuple[float, float]:
    """``(theta*, beta*)`` in radians for one configuration (validated; the fast path)."""
    psi, phi, r, R, nu = validate_config(psi, phi, r, R, nu)
    theta, beta, _ = _kernels.solve_one(psi, phi, r, R, nu)
    return theta, beta


def target_times(
    theta: float, psi: float, phi: float, r: float, R: float, v_D: float, v_A: float
) -> tuple[float, float]:
    """``(tau_D, tau_A)`` in seconds to the breaching point at relative angle ``theta``.

    ``tau_D``: great-circle arc on the hemisphere from the defender to ``B`` over ``v_D``;
    ``tau_A``: straight line on the ground from the intruder to ``B`` over ``v_A``.
    """
    psi, phi, r, R, _ = validate_config(psi, phi, r, R, 1.0)
    theta = _check_finite("theta", theta)
    v_D = _positive_speed("v_D", v_D)
    v_A = _positive_speed("v_A", v_A)
    tau_d, tau_a = _kernels.target_times(theta, phi, psi, r, R, v_D, v_A)
    return float(tau_d), float(tau_a)


def payoff(theta: float, psi: float, phi: float, r: float, R: float, v_D: float, v_A: float) -> float:
    """Eq. (3): ``p = tau_D - tau_A`` (s) for breaching angle ``theta``; the intruder maximises it."""
    tau_d, tau_a = target_times(theta, psi, phi, r, R, v_D, v_A)
    return tau_d - tau_a


def _positive_speed(name: str, value: float) -> float:
    v = _check_finite(name, value)
    if v <= 0.0:
        raise GameInputError(name, value, "> 0 (m/s)")
    return v


def solve(psi: float, phi: float, r: float, R: float, nu: float, v_D: float = 1.0) -> BreachingSolution:
    """Optimal breaching point with target times and payoff (``v_A = nu * v_D``)."""
    psi, phi, r, R, nu = validate_config(psi, phi, r, R, nu)
    v_D = _positive_speed("v_D", v_D)
    theta, beta, flag = _kernels.solve_one(psi, phi, r, R, nu)
    tau_d, tau_a = _kernels.target_times(theta, phi, psi, r, R, v_D, nu * v_D)
    return BreachingSolution(
        theta_rad=float(theta),
        beta_rad=float(beta),
        tau_defender_s=float(tau_d),
        tau_intruder_s=float(tau_a),
        payoff_s=float(tau_d - tau_a),
        dispersal=bool(flag == _kernels.FLAG_DISPERSAL),
    )


@dataclass(frozen=True, slots=True)
class BreachingArrays:
    """Vectorised solutions: one entry per configuration."""

    theta_rad: FloatArray
    beta_rad: FloatArray
    dispersal: NDArray[np.bool_]


def _as_float_array(value: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype=np.float64), shape)).ravel()


_INVALID = {
    1: ("", "a finite real number"),
    2: ("R", "> 0 (metres)"),
    3: ("r", "> R (the intruder starts outside the hemisphere)"),
    4: ("nu", "in (0, 1] (nu = v_A / v_D)"),
    5: ("phi", "in [0, pi/2]"),
}


def solve_many(psi: ArrayLike, phi: ArrayLike, r: ArrayLike, R: ArrayLike, nu: ArrayLike) -> BreachingArrays:
    """Optimal ``(theta*, beta*)`` for many configurations at once (broadcast together).

    The same algorithm as :func:`solve`, compiled over the whole batch; results agree to the last bit.
    Invalid entries raise :class:`GameInputError` naming the first offending index.
    """
    shape = np.broadcast_shapes(*(np.shape(x) for x in (psi, phi, r, R, nu)))
    names = ("psi", "phi", "r", "R", "nu")
    arrays = {name: _as_float_array(v, shape) for name, v in zip(names, (psi, phi, r, R, nu), strict=True)}
    psi_a, phi_a, r_a, R_a, nu_a = arrays.values()
    index, code = _kernels.first_invalid(psi_a, phi_a, r_a, R_a, nu_a)
    if index >= 0:
        name, accepted = _INVALID[int(code)]
        if not name:
            name = next(k for k, v in arrays.items() if not math.isfinite(v[index]))
        raise GameInputError(f"{name}[{index}]", float(arrays[name][index]), accepted)
    n = psi_a.shape[0]
    theta = np.empty(n)
    beta = np.empty(n)
    flags = np.empty(n, dtype=np.int8)
    kernel = _kernels.solve_many_parallel if n >= _PARALLEL_MIN else _kernels.solve_many
    kernel(psi_a, phi_a, r_a, R_a, nu_a, theta, beta, flags)
    return BreachingArrays(
        theta_rad=theta.reshape(shape),
        beta_rad=beta.reshape(shape),
        dispersal=(flags == _kernels.FLAG_DISPERSAL).reshape(shape),
    )


def warm_up() -> None:
    """Compile (or load from numba's cache) the solver kernels; call before timing."""
    _kernels.warm_up()
