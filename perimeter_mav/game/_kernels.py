"""Compiled kernels of the breaching-point solver (numba, no Python objects inside).

The public, validated API is in :mod:`perimeter_mav.game.breaching`; these functions assume valid input.
Notation (paper, section II-III): relative azimuth ``psi``, defender elevation ``phi``, intruder distance
``r``, hemisphere radius ``R``, speed ratio ``nu = v_A / v_D``; breaching angle ``theta`` (from the
defender's azimuth) and approach angle ``beta``. ``rr = r / R`` and ``u = theta - psi``.

Derivation (docs/game.md has the long form). With the defender's great-circle target time
``tau_D = R * gamma(theta) / v_D``, ``cos gamma = cos(phi) cos(theta)``, and the intruder's straight-line
target time ``tau_A = |AB| / v_A``, the payoff of eq. (3) has

    dp/dtheta = (R / v_A) * (nu * f_D(theta) - cos(beta(theta)))

    f_D = cos(phi) sin(theta) / sqrt(1 - cos^2(phi) cos^2(theta))          (the right side of eq. (1))
    cos(beta) = rr sin(u) / |AB|/R                                          (eq. (4) solved for beta)

so eqs. (1) and (4) are exactly the stationarity condition of the payoff. For ``psi`` in ``[0, pi]`` the
global maximiser over the visible arc ``|u| <= acos(1/rr)`` lies in ``u in [0, min(acos(1/rr), pi - psi)]``:
every breaching angle on the far side (``theta < 0``, or past ``pi``) has a mirror image ``-theta`` (or
``2 pi - theta``) that is as far from the defender and no farther from the intruder. On that interval
``h = nu f_D - cos beta`` starts non-negative and ends non-positive, and it changes sign exactly once
(checked on 2e5 random configurations with a 2001-point grid, and by the property tests against brute
force), so a bracketed Newton iteration finds the maximiser. ``psi < 0`` is the mirror image.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

HALF_PI = 0.5 * math.pi
TWO_PI = 2.0 * math.pi
_U_TOL = 4e-16
_STEP_TOL = 1e-9  # relative to the smallest feature scale, min(u, sin phi): see solve_one
_MAX_ITER = 60

# Outcome flags returned with each solution.
FLAG_REGULAR = 0
FLAG_DISPERSAL = 1  # psi == 0 and two symmetric maxima +-theta exist; +theta (or the psi sign) is returned
FLAG_STRAIGHT_IN = 2  # psi == 0 and theta = 0 is the maximiser (defender high above the intruder's line)


@njit(cache=True, fastmath=False)
def _h(u, spsi, cpsi, cphi, sphi, rr, nu):  # type: ignore[no-untyped-def]
    """Stationarity residual ``nu f_D - cos beta`` and its derivative in ``u`` (``0 <= u < pi/2``)."""
    su = math.sin(u)
    cu = math.cos(u)
    s = spsi * cu + cpsi * su  # sin(theta), theta = psi + u
    c = cpsi * cu - spsi * su  # cos(theta)
    S2 = s * s + c * c * sphi * sphi  # = 1 - cos^2 phi cos^2 theta, without cancellation
    S = math.sqrt(S2)
    d2 = (rr - 1.0) * (rr - 1.0) + 2.0 * rr * su * su / (1.0 + cu)  # |AB|^2 / R^2, 1 - cos u stably
    d = math.sqrt(d2)
    h = nu * cphi * s / S - rr * su / d
    dfd = cphi * c * sphi * sphi / (S2 * S)
    dcosb = rr * (cu * d2 - rr * su * su) / (d2 * d)
    return h, nu * dfd - dcosb


@njit(cache=True, fastmath=False)
def solve_one(psi, phi, r, R, nu):  # type: ignore[no-untyped-def]
    """Optimal breaching angle and approach angle ``(theta, beta, flag)`` for one valid configuration.

    ``psi`` must already be wrapped to ``(-pi, pi]``.
    """
    sign = 1.0
    if psi < 0.0:
        sign = -1.0
        psi = -psi
    rr = r / R
    cphi = math.cos(phi)
    sphi = math.sin(phi)
    if phi >= HALF_PI:
        cphi = 0.0
        sphi = 1.0
    a = math.acos(1.0 / rr)  # half-width of the visible arc
    u_hi = min(a, math.pi - psi)
    flag = FLAG_REGULAR
    if psi == 0.0:
        # Dispersal surface: theta = 0 is stationary; it is the maximiser iff p''(0) <= 0, i.e.
        # nu cot(phi) <= rr / (rr - 1); otherwise two symmetric maxima exist.
        if nu * cphi * (rr - 1.0) <= rr * sphi:
            return 0.0, HALF_PI, FLAG_STRAIGHT_IN
        flag = FLAG_DISPERSAL
    if cphi == 0.0 or u_hi <= 0.0:
        u = 0.0
    elif sphi == 0.0:
        # Defender on the base: the 2D result, cos(beta) = nu (clamped where the kink at theta = pi binds).
        u = min(math.acos(nu / rr) - math.acos(nu), u_hi)
    else:
        spsi = math.sin(psi)
        cpsi = math.cos(psi)
        lo = 0.0
        hi = u_hi
        # With phi > 0 and nu <= 1, h < 0 at u_hi (tangent point: nu f_D < 1; antipode: -cos beta < 0),
        # so [0, u_hi] always brackets the sign change.
        # Initial guess: the planar (phi = 0) solution, clipped into the bracket.
        u = min(max(math.acos(nu / rr) - math.acos(nu), 0.0), u_hi)
        if not (lo < u < hi):
            u = 0.5 * (lo + hi)
        # Bracketed Newton: the bracket [lo, hi] always holds the sign change of h; a step leaving it,
        # or taken where h is not decreasing, is replaced by bisection. Newton converges quadratically with
        # a constant ~ 1 / (the smallest feature scale of h): u itself, and sin(phi) (the width of the kink of
        # f_D at theta = 0, pi). A step below _STEP_TOL times that scale leaves an error far below rounding.
        for _ in range(_MAX_ITER):
            h, dh = _h(u, spsi, cpsi, cphi, sphi, rr, nu)
            if h > 0.0:
                lo = u
            elif h < 0.0:
                hi = u
            else:
                break
            u_new = u - h / dh if dh < 0.0 else -1.0
            if not (lo < u_new < hi):
                u_new = 0.5 * (lo + hi)
                if hi - lo <= _U_TOL:
                    u = u_new
                    break
            elif abs(u_new - u) <= _STEP_TOL * min(u_new, sphi):
                u = u_new
                break
            u = u_new
    theta = psi + u
    # Approach angle from the geometry of the triangle O-B-A (eq. (4)); equals eq. (1) at the optimum.
    sh = math.sin(0.5 * u)
    d = math.sqrt((rr - 1.0) * (rr - 1.0) + 4.0 * rr * sh * sh)
    cosb = min(max(rr * math.sin(u) / d, -1.0), 1.0)
    beta = math.acos(cosb)
    return sign * theta, beta, flag


@njit(cache=True, fastmath=False)
def wrap(angle):  # type: ignore[no-untyped-def]
    """Wrap an angle to ``(-pi, pi]``."""
    w = angle - TWO_PI * math.floor((angle + math.pi) / TWO_PI)
    if w <= -math.pi:
        w += TWO_PI
    elif w > math.pi:
        w -= TWO_PI
    return w


@njit(cache=True, fastmath=False)
def first_invalid(psi, phi, r, R, nu):  # type: ignore[no-untyped-def]
    """``(index, code)`` of the first invalid configuration, or ``(-1, 0)``.

    Codes: 1 not finite (any argument), 2 R <= 0, 3 r <= R, 4 nu outside (0, 1], 5 phi outside [0, pi/2].
    """
    for i in range(psi.shape[0]):
        if not (
            math.isfinite(psi[i])
            and math.isfinite(phi[i])
            and math.isfinite(r[i])
            and math.isfinite(R[i])
            and math.isfinite(nu[i])
        ):
            return i, 1
        if not R[i] > 0.0:
            return i, 2
        if not r[i] > R[i]:
            return i, 3
        if not (0.0 < nu[i] <= 1.0):
            return i, 4
        if not (0.0 <= phi[i] <= HALF_PI):
            return i, 5
    return -1, 0


@njit(cache=True, fastmath=False, parallel=True)
def solve_many_parallel(psi, phi, r, R, nu, theta_out, beta_out, flag_out):  # type: ignore[no-untyped-def]
    """:func:`solve_many` over the machine's cores (worth it above ~10^4 configurations)."""
    for i in prange(psi.shape[0]):
        t, b, f = solve_one(wrap(psi[i]), phi[i], r[i], R[i], nu[i])
        theta_out[i] = t
        beta_out[i] = b
        flag_out[i] = f


@njit(cache=True, fastmath=False)
def solve_many(psi, phi, r, R, nu, theta_out, beta_out, flag_out):  # type: ignore[no-untyped-def]
    """Vectorised :func:`solve_one` over 1-D arrays of equal length (``psi`` is wrapped here)."""
    for i in range(psi.shape[0]):
        t, b, f = solve_one(wrap(psi[i]), phi[i], r[i], R[i], nu[i])
        theta_out[i] = t
        beta_out[i] = b
        flag_out[i] = f


@njit(cache=True, fastmath=False)
def target_times(theta, phi, psi, r, R, v_D, v_A):  # type: ignore[no-untyped-def]
    """``(tau_D, tau_A)``: great-circle arc from D to B over ``v_D``, straight line A to B over ``v_A``."""
    cphi = math.cos(phi)
    sphi = math.sin(phi)
    s = math.sin(theta)
    c = math.cos(theta)
    gamma = math.atan2(math.sqrt(sphi * sphi + cphi * cphi * s * s), cphi * c)
    sh = math.sin(0.5 * (theta - psi))
    dist = math.sqrt((r - R) * (r - R) + 4.0 * r * R * sh * sh)
    return R * gamma / v_D, dist / v_A


def warm_up() -> None:
    """Compile (or load from cache) every kernel once."""
    solve_one(0.9, 0.9, 2.0, 1.0, 1.0)
    one = np.ones(1)
    for kernel in (solve_many, solve_many_parallel):
        kernel(one * 0.9, one * 0.9, one * 2.0, one, one, np.empty(1), np.empty(1), np.empty(1, np.int8))
    target_times(1.0, 0.9, 0.9, 2.0, 1.0, 1.0, 1.0)
    first_invalid(one, one, one * 2.0, one, one)
    solve_far_side(0.01, 0.2, 2.0, 1.0, 1.0)


@njit(cache=True, fastmath=False)
def solve_far_side(psi, phi, r, R, nu):  # type: ignore[no-untyped-def]
    """Local payoff maximum on the side of the defender *opposite* to ``sign(psi)``, if one exists.

    Returns ``(theta, found)``. For ``psi >= 0`` this searches ``theta in [psi - acos(R/r), 0]``
    (``u in [-a, -psi]``), where ``h = nu f_D - cos beta`` is positive at both ends; a local maximum exists
    iff ``h`` dips below zero in between: the first sign change (``+`` to ``-``) is that maximum. Near the
    dispersal surface it is the continuation of the second of the two symmetric maxima.
    """
    sign = 1.0
    if psi < 0.0:
        sign = -1.0
        psi = -psi
    rr = r / R
    cphi = math.cos(phi)
    sphi = math.sin(phi)
    if phi >= HALF_PI:
        return 0.0, False
    a = math.acos(1.0 / rr)
    lo = -a
    hi = -psi
    if hi <= lo:
        return 0.0, False
    # Work in the mirror image (theta -> -theta, psi -> -psi): then u' = -u runs over [psi, a].
    spsi = math.sin(-psi)
    cpsi = math.cos(-psi)
    # golden-section search for the minimum of h on [psi, a] (in u' = theta' - (-psi) coordinates)
    g = 0.5 * (math.sqrt(5.0) - 1.0)
    x0 = psi
    x3 = a
    x1 = x3 - g * (x3 - x0)
    x2 = x0 + g * (x3 - x0)
    f1, _ = _h(x1, spsi, cpsi, cphi, sphi, rr, nu)
    f2, _ = _h(x2, spsi, cpsi, cphi, sphi, rr, nu)
    for _ in range(80):
        if f1 < f2:
            x3 = x2
            x2 = x1
            f2 = f1
            x1 = x3 - g * (x3 - x0)
            f1, _ = _h(x1, spsi, cpsi, cphi, sphi, rr, nu)
        else:
            x0 = x1
            x1 = x2
            f1 = f2
            x2 = x0 + g * (x3 - x0)
            f2, _ = _h(x2, spsi, cpsi, cphi, sphi, rr, nu)
        if x3 - x0 < 1e-12:
            break
    u_min = 0.5 * (x1 + x2)
    h_min, _ = _h(u_min, spsi, cpsi, cphi, sphi, rr, nu)
    if h_min >= 0.0:
        return 0.0, False
    # In the mirror the local max of p is where h goes from + to -, between psi and u_min.
    blo = psi
    bhi = u_min
    for _ in range(200):
        mid = 0.5 * (blo + bhi)
        hm, _ = _h(mid, spsi, cpsi, cphi, sphi, rr, nu)
        if hm > 0.0:
            blo = mid
        else:
            bhi = mid
        if bhi - blo <= 4e-16:
            break
    theta_mirror = -psi + 0.5 * (blo + bhi)
    return -sign * theta_mirror, True
