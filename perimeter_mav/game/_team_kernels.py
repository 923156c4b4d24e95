"""Compiled kernels of the team game (numba, no Python objects inside); the validated API is elsewhere.

- :func:`pair_payoffs`: the N x M payoff matrix in one call, each pair's relative coordinates
  (:func:`perimeter_mav.game.frames.relative_config`), the solver's own kernel
  (:func:`perimeter_mav.game._kernels.solve_one`, which ``solve_many`` runs) and the target times.
- :func:`team_step`: one step of the first-order team game for every player at once, the exact path's
  algorithm and arithmetic (:mod:`perimeter_mav.game.motion` with the strategies' ``aim_azimuth``): the
  optimal aim with the defender's hedge or the intruder's side hysteresis (:mod:`perimeter_mav.game.
  dispersal`), or the aim at the intruder's own azimuth (``baseline`` / ``straight``), the great-circle
  and straight moves, the step's first event. The same operations in the same order, with CPython's
  ``math.hypot`` and ``math.remainder`` ported (:func:`py_hypot`, :func:`py_wrap`: numba would call libm's
  ``hypot``), Python's ``max`` / ``min`` (:func:`_pymax`), and numpy's 3-vector dot as the plain sum it
  is here; so the batch path gives the exact path's game bit for bit (docs/teams.md, "Two paths";
  tests/unit/game/test_teamgame.py checks it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from perimeter_mav.game._kernels import (
    FLAG_DISPERSAL,
    FLAG_STRAIGHT_IN,
    solve_far_side,
    solve_one,
    target_times,
)

RULE_OPTIMAL = 0  # the optimal aim (with the role's dispersal rule)
RULE_AZIMUTH = 1  # the intruder's own azimuth (defender baseline, intruder straight)

EVENT_NONE = 0
EVENT_BREACH = 1
EVENT_CAPTURE = 2
EVENT_BASE = 3
EVENT_TIMEOUT = 4

_TIE_BAND_RAD = 0.25  # perimeter_mav.game.dispersal.TIE_BAND_RAD


_T27 = 134217729.0  # 2**27 + 1: Veltkamp's splitting constant
_TWO_PI = 2.0 * math.pi  # frames.TWO_PI


@njit(cache=True, fastmath=False)
def _split(x):  # type: ignore[no-untyped-def]
    t = x * _T27
    hi = t - (t - x)
    return hi, x - hi


@njit(cache=True, fastmath=False)
def _dl_mul(x, y):  # type: ignore[no-untyped-def]
    """``x * y`` and its exact rounding error (Dekker; CPython's dl_mul)."""
    z = x * y
    xh, xl = _split(x)
    yh, yl = _split(y)
    return z, ((xh * yh - z) + xh * yl + xl * yh) + xl * yl


@njit(cache=True, fastmath=False)
def py_hypot(a, b):  # type: ignore[no-untyped-def]
    """CPython's ``math.hypot(a, b)`` (Modules/mathmodule.c vector_norm) for finite arguments, bit for bit.

    libm's ``hypot``, which numba calls for ``math.hypot``, differs from it in the last bit of about one
    result in 500; the exact path computes with CPython's.
    """
    x0, x1 = abs(a), abs(b)
    mx = x1 if x1 > x0 else x0
    if mx == 0.0 or math.isinf(mx):
        return mx
    _, max_e = math.frexp(mx)
    if max_e < -1023:  # subnormal: CPython rescales by DBL_MIN (never met by a game's positions)
        return math.sqrt(x0 * x0 + x1 * x1)
    scale = math.ldexp(1.0, -max_e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for x in (x0 * scale, x1 * scale):
        hi, lo = _dl_mul(x, x)
        total = csum + hi
        frac2 += (csum - total) + hi
        csum = total
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _dl_mul(-h, h)
    total = csum + hi
    frac2 += (csum - total) + hi
    csum = total
    frac1 += lo
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return h / scale


@njit(cache=True, fastmath=False)
def py_wrap(angle):  # type: ignore[no-untyped-def]
    """frames.wrap_angle: ``math.remainder(angle, 2 pi)`` (CPython's m_remainder, exact), -pi to pi."""
    absx, absy = abs(angle), _TWO_PI
    m = np.fmod(absx, absy)
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:
        r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
    w = math.copysign(1.0, angle) * r
    return math.pi if w == -math.pi else w


@njit(cache=True, fastmath=False)
def _pymax(a, b):  # type: ignore[no-untyped-def]
    """Python's ``max(a, b)`` (the first unless the second is greater: the sign of a zero is kept)."""
    return b if b > a else a


@njit(cache=True, fastmath=False)
def _pymin(a, b):  # type: ignore[no-untyped-def]
    """Python's ``min(a, b)``."""
    return b if b < a else a


@njit(cache=True, fastmath=False)
def relative(dx, dy, dz, ax, ay):  # type: ignore[no-untyped-def]
    """``(psi, phi, r, psi_D)``: frames.relative_config of a defender and an intruder, bit for bit."""
    horizontal = py_hypot(dx, dy)
    rho = py_hypot(horizontal, dz)
    psi_d = py_wrap(math.atan2(dy, dx) if horizontal > 0.0 else 0.0)
    phi = _pymin(_pymax(math.atan2(dz, horizontal) if rho > 0.0 else 0.0, 0.0), math.pi / 2.0)
    psi = py_wrap(math.atan2(ay, ax) - psi_d)
    return psi, phi, py_hypot(ax, ay), psi_d


@njit(cache=True, fastmath=False)
def pair_payoffs(D, A, vD, vA, R, nu_fixed, d_on, a_on, payoff, theta_abs, tau_d, tau_a, nu, delay, straight, theta_rel, flag, active, in_domain, winning, d_act, a_act):  # type: ignore[no-untyped-def]  # fmt: skip
    """Fill the outputs (payoff.PairPayoff's fields): payoff ``tau_D - tau_A`` at the optimal breaching point.

    ``nu_fixed > 0``: every pair assumes that speed ratio; else each pair's ``v_A / v_D``. The solver runs
    with ``min(nu, 1)`` (a faster intruder is outside its domain: ``in_domain`` false, never ``winning``). A
    pair with a player out of the game gets ``payoff = +inf`` and NaN elsewhere. The relative coordinates
    are :func:`relative`'s, its per-player parts computed once per player.
    """
    r_min = R * (1.0 + 1e-12)  # on the perimeter itself the breaching point is A (pointgame.OptimalAim)
    N, M = D.shape[0], A.shape[0]
    psi_a, r_a = np.empty(M), np.empty(M)
    for k in range(M):
        psi_a[k] = math.atan2(A[k, 1], A[k, 0])
        r_a[k] = py_hypot(A[k, 0], A[k, 1])
        straight[k] = max((r_a[k] - R) / vA[k], 0.0)
        a_act[k] = False
    for i in range(N):
        d_act[i] = False
        horizontal = py_hypot(D[i, 0], D[i, 1])
        rho = py_hypot(horizontal, D[i, 2])
        psi_d = py_wrap(math.atan2(D[i, 1], D[i, 0]) if horizontal > 0.0 else 0.0)
        phi = _pymin(_pymax(math.atan2(D[i, 2], horizontal) if rho > 0.0 else 0.0, 0.0), math.pi / 2.0)
        for k in range(M):
            on = d_on[i] and a_on[k]
            active[i, k] = on
            if not on:
                payoff[i, k] = np.inf
                theta_abs[i, k] = tau_d[i, k] = tau_a[i, k] = nu[i, k] = delay[i, k] = theta_rel[i, k] = (
                    np.nan
                )
                in_domain[i, k] = winning[i, k] = False
                flag[i, k] = -1
                continue
            d_act[i] = a_act[k] = True
            psi = py_wrap(psi_a[k] - psi_d)
            r = _pymax(r_a[k], r_min)
            n = nu_fixed if nu_fixed > 0.0 else vA[k] / vD[i]
            theta, _, f = solve_one(psi, phi, r, R, _pymin(n, 1.0))
            td, ta = target_times(theta, phi, psi, r, R, vD[i], vA[k])
            payoff[i, k] = td - ta
            theta_abs[i, k] = psi_d + theta
            theta_rel[i, k] = theta
            flag[i, k] = f
            tau_d[i, k] = td
            tau_a[i, k] = ta
            nu[i, k] = n
            delay[i, k] = ta - straight[k]
            in_domain[i, k] = n <= 1.0
            winning[i, k] = n <= 1.0 and td - ta < 0.0


@njit(cache=True, fastmath=False)
def threats(payoff, in_domain, current, margin_s, out):  # type: ignore[no-untyped-def]
    """payoff.most_threatening: each intruder's lowest-payoff defender (in the domain first), kept by margin.

    ``margin_s`` (M,): intruder ``k`` keeps ``current[k]`` while its payoff is within ``margin_s[k]``.
    """
    N, M = payoff.shape
    for k in range(M):
        any_in = False
        for i in range(N):
            any_in = any_in or in_domain[i, k]
        best, low = -1, np.inf
        for i in range(N):
            key = payoff[i, k] if (in_domain[i, k] or not any_in) else np.inf
            if key < low:
                best, low = i, key
        c = current[k]
        if best >= 0 and c >= 0:
            key = payoff[c, k] if (in_domain[c, k] or not any_in) else np.inf
            if key < np.inf and key <= low + margin_s[k]:
                best = c
        out[k] = best


@njit(cache=True, fastmath=False)
def delayers(winning, a_on, d_on, delay, target, moved):  # type: ignore[no-untyped-def]
    """assignment._delayers: defenders outside a winning pair to the uncovered intruder they delay most.

    ``target`` (N,) is updated in place (-1: none); ``moved`` marks the defenders it changed.
    """
    N, M = winning.shape
    covered = np.zeros(M, np.bool_)
    win_pair = np.zeros(N, np.bool_)
    for i in range(N):
        k = target[i]
        if k >= 0 and winning[i, k]:
            win_pair[i] = True
            covered[k] = True
    pool = np.zeros(M, np.bool_)
    any_open = False
    for k in range(M):
        pool[k] = a_on[k] and not covered[k]
        any_open = any_open or pool[k]
    if not any_open:
        for k in range(M):
            pool[k] = a_on[k]
    for i in range(N):
        k = target[i]
        if win_pair[i] or not d_on[i] or (k >= 0 and pool[k]):
            continue
        best, value = -1, -np.inf
        for j in range(M):
            if pool[j] and (best < 0 or delay[i, j] > value):
                best, value = j, delay[i, j]
        if best >= 0:
            target[i] = best
            moved[i] = True


@njit(cache=True, fastmath=False)
def steady(winning, a_on, d_on, target, won_prev, delaying, won_now):  # type: ignore[no-untyped-def]
    """assignment._Policy._steady: ``(busy, k_now, bound)``; ``won_now``: each current pair winning now.

    ``busy``: an intruder left, a pair was lost, an active defender has no intruder, or (``delaying``) a
    delaying defender's intruder is covered by a winning pair while another is not. ``k_now``: the distinct
    intruders the current pairs win; ``bound``: defenders with a winning pair or intruders with one,
    whichever fewer (no matching is larger).
    """
    N, M = winning.shape
    busy = False
    covered = np.zeros(M, np.bool_)
    k_now = 0
    for i in range(N):
        k = target[i]
        won_now[i] = False
        if k < 0:
            busy = busy or d_on[i]
            continue
        if not a_on[k]:
            busy = True
            continue
        won_now[i] = winning[i, k]
        if won_now[i] and not covered[k]:
            covered[k] = True
            k_now += 1
        if won_prev[i] and not won_now[i]:
            busy = True
    rows = 0
    cols = np.zeros(M, np.bool_)
    for i in range(N):
        any_row = False
        for k in range(M):
            if winning[i, k]:
                any_row = True
                cols[k] = True
        rows += any_row
    n_cols = 0
    for k in range(M):
        n_cols += cols[k]
    if delaying and not busy:
        any_open = False
        for k in range(M):
            any_open = any_open or (a_on[k] and not covered[k])
        for i in range(N):
            k = target[i]
            if any_open and k >= 0 and not won_now[i] and covered[k]:
                busy = True
    return busy, k_now, min(rows, n_cols)


@njit(cache=True, fastmath=False)
def _payoff(theta, psi, phi, r, R, nu):  # type: ignore[no-untyped-def]
    tau_d, tau_a = target_times(theta, phi, psi, r, R, 1.0, nu)  # dispersal._payoff with v_D = 1
    return tau_d - tau_a


@njit(cache=True, fastmath=False)
def hedge_theta(theta, flag, psi, phi, r, R, nu, margin):  # type: ignore[no-untyped-def]
    """:class:`perimeter_mav.game.dispersal.DefenderHedge` ``choose`` (``v_D = 1``, as OptimalAim).

    ``theta``, ``flag``: ``solve_one`` of the configuration (the payoff kernel's).
    """
    if flag == FLAG_DISPERSAL:
        return 0.0
    if flag == FLAG_STRAIGHT_IN or abs(psi) > _TIE_BAND_RAD:
        return theta
    other, found = solve_far_side(psi, phi, r, R, nu)
    if found:
        gap = _payoff(theta, psi, phi, r, R, nu) - _payoff(other, psi, phi, r, R, nu)
        margin_s = margin * R
        w = 1.0 if margin_s <= 0.0 else _pymin(1.0, 0.5 + _pymax(gap, 0.0) / (2.0 * margin_s))
        if w < 1.0:
            return w * theta + (1.0 - w) * other
    return theta


@njit(cache=True, fastmath=False)
def side_theta(theta, psi, phi, r, R, nu, margin_s, side):  # type: ignore[no-untyped-def]
    """:class:`perimeter_mav.game.dispersal.SideHysteresis` ``choose``: ``(theta, side)``; ``theta``: solve_one's."""
    s = 1 if theta > 0.0 else (-1 if theta < 0.0 else 0)
    if s == 0 or side == 0 or s == side:
        if s != 0 and s != side:
            side = s
        return theta, side
    other, found = solve_far_side(psi, phi, r, R, nu)
    if (
        found
        and math.copysign(1.0, other) == side
        and _payoff(theta, psi, phi, r, R, nu) - _payoff(other, psi, phi, r, R, nu) <= margin_s
    ):
        return other, side
    return theta, s


@njit(cache=True, fastmath=False)
def aim(d, a, R, nu, theta, flag, rule, defender, margin, side):  # type: ignore[no-untyped-def]
    """``(has_aim, azimuth, side)``: a player's aim against its opponent (strategy ``aim_azimuth``).

    ``theta``, ``flag``: the pair's ``solve_one`` (from the payoff kernel: the same configuration).
    """
    psi, phi, r, psi_d = relative(d[0], d[1], d[2], a[0], a[1])
    if not (phi > 0.0 or abs(psi) > 0.0):
        return False, 0.0, side  # the game of this pair is decided
    if rule == RULE_AZIMUTH:
        return True, math.atan2(a[1], a[0]), side
    r = _pymax(r, R * (1.0 + 1e-12))
    if defender:
        return True, psi_d + hedge_theta(theta, flag, psi, phi, r, R, nu, margin), side
    theta, side = side_theta(theta, psi, phi, r, R, nu, margin, side)
    return True, psi_d + theta, side


@njit(cache=True, fastmath=False)
def _norm3(x, y, z):  # type: ignore[no-untyped-def]
    return math.sqrt(x * x + y * y + z * z)


@njit(cache=True, fastmath=False)
def defender_at(d, has, b_az, R, dl, f, out):  # type: ignore[no-untyped-def]
    """``out`` = the defender after the fraction ``f`` of its step: moves.move_defender_arc's operations."""
    if not has or f <= 0.0:
        out[:] = d
        return
    step = f * dl
    nd = _norm3(d[0], d[1], d[2])
    ux, uy, uz = d[0] / nd, d[1] / nd, d[2] / nd
    bx, by, bz = R * math.cos(b_az), R * math.sin(b_az), 0.0  # moves.breaching_point
    nb = _norm3(bx, by, bz)
    vx, vy, vz = bx / nb, by / nb, bz / nb
    cos_g = ux * vx + uy * vy + uz * vz
    px, py, pz = vx - cos_g * ux, vy - cos_g * uy, vz - cos_g * uz
    sin_g = _norm3(px, py, pz)
    if R * math.atan2(sin_g, cos_g) <= step:
        out[0], out[1], out[2] = R * vx, R * vy, R * vz
        return
    if sin_g < 1e-15:  # antipodal: along the base circle
        px, py, pz = -uy, ux, 0.0
        sin_g = _norm3(px, py, pz)
        if sin_g == 0.0:
            sin_g = 1.0
    tx, ty, tz = px / sin_g, py / sin_g, pz / sin_g
    delta = step / R
    c, s = math.cos(delta), math.sin(delta)
    out[0] = R * (c * ux + s * tx)
    out[1] = R * (c * uy + s * ty)
    out[2] = _pymax(R * (c * uz + s * tz), 0.0)


@njit(cache=True, fastmath=False)
def intruder_at(a, has, b_az, R, dla, f, out):  # type: ignore[no-untyped-def]
    """``out`` = the intruder after the fraction ``f`` of its step (motion.IntruderMotion's operations)."""
    if not has or f <= 0.0:
        out[:] = a
        return
    bx, by, bz = R * math.cos(b_az), R * math.sin(b_az), 0.0
    dx, dy, dz = bx - a[0], by - a[1], bz - a[2]
    dist = _norm3(dx, dy, dz)
    step = f * dla
    if dist <= step:
        out[0], out[1], out[2] = bx, by, bz
        return
    q = step / dist
    out[0], out[1], out[2] = a[0] + dx * q, a[1] + dy * q, a[2] + dz * q


@njit(cache=True, fastmath=False)
def _gap(d, a):  # type: ignore[no-untyped-def]
    return py_wrap(math.atan2(a[1], a[0]) - math.atan2(d[1], d[0]))


@njit(cache=True, fastmath=False)
def capture_fraction(d, hd, bd, dl, a, ha, ba, dla, R, c, pd, pa):  # type: ignore[no-untyped-def]  # fmt: skip
    """motion.capture_fraction for one pair (``pd``, ``pa``: scratch vectors); -1 when none."""
    z_tol = 1e-12 * R
    gap0 = _gap(d, a)
    if d[2] <= z_tol and R * abs(gap0) <= c:
        return 0.0
    defender_at(d, hd, bd, R, dl, 1.0, pd)
    intruder_at(a, ha, ba, R, dla, 1.0, pa)
    gap1 = _gap(pd, pa)
    z1 = pd[2]
    crossed = z1 <= z_tol and gap0 * gap1 < 0.0 and abs(gap0 - gap1) < math.pi
    if not ((z1 <= z_tol and R * abs(gap1) <= c) or crossed):
        return -1.0
    lo, hi = 0.0, 1.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        defender_at(d, hd, bd, R, dl, mid, pd)
        intruder_at(a, ha, ba, R, dla, mid, pa)
        gap = _gap(pd, pa)
        if pd[2] <= z_tol and (R * abs(gap) <= c or gap * gap0 <= 0.0):
            hi = mid
        else:
            lo = mid
    return hi


@njit(cache=True, fastmath=False)
def _base_fraction(d, has, b_az, R, dl):  # type: ignore[no-untyped-def]
    """motion.DefenderMotion.base_fraction (arc step); -1 when none."""
    if not has or d[2] <= 0.0:
        return -1.0
    bx, by, bz = R * math.cos(b_az), R * math.sin(b_az), 0.0  # frames.great_circle_angle(d, B)
    cx, cy, cz = d[1] * bz - d[2] * by, d[2] * bx - d[0] * bz, d[0] * by - d[1] * bx
    remaining = R * math.atan2(_norm3(cx, cy, cz), d[0] * bx + d[1] * by + d[2] * bz)
    return remaining / dl if remaining <= dl else -1.0


@njit(cache=True, fastmath=False)
def _aims(D, A, on, target, opp, drule, arule, nu, theta, flag, R, margins, side, has_d, az_d, has_a, az_a):  # type: ignore[no-untyped-def]  # fmt: skip
    """Every player's aim this tick (``side``: the intruders' hysteresis state, updated)."""
    for i in range(D.shape[0]):
        k = target[i]
        has_d[i] = False
        if k >= 0:
            n = _pymin(nu[i, k], 1.0)
            has_d[i], az_d[i], _ = aim(
                D[i], A[k], R, n, theta[i, k], flag[i, k], drule[i], True, margins[0], 0
            )
    for k in range(A.shape[0]):
        has_a[k] = False
        j = opp[k]
        if on[k] and j >= 0:
            n = _pymin(nu[j, k], 1.0)
            has_a[k], az_a[k], side[k] = aim(
                D[j], A[k], R, n, theta[j, k], flag[j, k], arule[k], False, margins[1], side[k]
            )


@njit(cache=True, fastmath=False)
def _first_event(D, A, on, based, nu, vD, vA, c, R, dt, has_d, az_d, has_a, az_a):  # type: ignore[no-untyped-def]  # fmt: skip
    """The step's first event ``(f, event, first index, second index)``; ``f = 2`` when there is none."""
    N, M = D.shape[0], A.shape[0]
    best_f, best_ev, best_1, best_2 = 2.0, EVENT_NONE, -1, -1
    pd, pa, end = np.empty(3), np.empty(3), np.empty((N, 3))
    for i in range(N):
        defender_at(D[i], has_d[i], az_d[i], R, vD[i] * dt, 1.0, end[i])
    for k in range(M):  # breach: order 0
        if on[k] and has_a[k]:
            bx, by = R * math.cos(az_a[k]), R * math.sin(az_a[k])
            remaining = _norm3(bx - A[k, 0], by - A[k, 1], 0.0 - A[k, 2])
            dla = vA[k] * dt
            if remaining <= dla and remaining / dla < best_f:
                best_f, best_ev, best_1, best_2 = remaining / dla, EVENT_BREACH, k, -1
    z_tol = 1e-12 * R
    for k in range(M):  # capture: order 1, by intruder then defender
        if not on[k]:
            continue
        for i in range(N):
            if nu[i, k] > 1.0 or not (D[i, 2] <= z_tol or end[i, 2] <= z_tol):
                continue
            f = capture_fraction(D[i], has_d[i], az_d[i], vD[i] * dt, A[k], has_a[k], az_a[k], vA[k] * dt, R, c[i], pd, pa)  # fmt: skip
            if f >= 0.0 and f < best_f:
                best_f, best_ev, best_1, best_2 = f, EVENT_CAPTURE, k, i
    for i in range(N):  # defender_base: order 2
        if not based[i]:
            f = _base_fraction(D[i], has_d[i], az_d[i], R, vD[i] * dt)
            if f >= 0.0 and f < best_f:
                best_f, best_ev, best_1, best_2 = f, EVENT_BASE, i, -1
    return best_f, best_ev, best_1, best_2


@njit(cache=True, fastmath=False)
def team_step(D, A, on, based, target, opp, drule, arule, nu, theta, flag, vD, vA, c, R, dt, t, t_limit, margins, side, D_out, A_out, az_d):  # type: ignore[no-untyped-def]  # fmt: skip
    """One step for every player: ``(f, event, first index, second index)``; positions into the outputs.

    Events and their indices: breach (intruder, -1), capture (intruder, defender), defender_base
    (defender, -1), timeout (-1, -1), none. The step is cut at its first event; ties: lower fraction,
    then breach, capture, base, then lower indices (the exact path's order). ``margins``: the defenders'
    hedge margin and the intruders' side margin; ``side``: the intruders' committed sides (updated);
    ``az_d``: each defender's aim (NaN: none).
    """
    N, M = D.shape[0], A.shape[0]
    has_d, has_a = np.zeros(N, np.bool_), np.zeros(M, np.bool_)
    az_a = np.zeros(M)
    _aims(D, A, on, target, opp, drule, arule, nu, theta, flag, R, margins, side, has_d, az_d, has_a, az_a)
    f, ev, i1, i2 = _first_event(D, A, on, based, nu, vD, vA, c, R, dt, has_d, az_d, has_a, az_a)
    if ev == EVENT_NONE:
        f = 1.0
    if t + f * dt >= t_limit and (ev == EVENT_NONE or t + f * dt > t_limit):
        f, ev, i1, i2 = (t_limit - t) / dt, EVENT_TIMEOUT, -1, -1
    for i in range(N):
        defender_at(D[i], has_d[i], az_d[i], R, vD[i] * dt, f, D_out[i])
        if not has_d[i]:
            az_d[i] = np.nan
    for k in range(M):
        intruder_at(A[k], on[k] and has_a[k], az_a[k], R, vA[k] * dt, f, A_out[k])
    return f, ev, i1, i2


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel once."""
    from perimeter_mav.game.payoff import most_threatening, pair_payoffs_checked

    D = np.array([[5.0, 0.0, 8.0]])
    A = np.array([[20.0, 3.0, 0.0]])
    one = np.ones(1)
    yes = np.ones(1, np.bool_)
    pay = pair_payoffs_checked(D, A, one, one, 10.0, None, yes, yes)
    most_threatening(pay)
    delayers(pay.winning, yes, yes, pay.delay_s, np.zeros(1, np.int64), np.zeros(1, np.bool_))
    steady(pay.winning, yes, yes, np.zeros(1, np.int64), yes.copy(), True, yes.copy())
    idx = np.zeros(1, np.int64)
    rule = np.zeros(1, np.int8)
    team_step(D, A, yes, ~yes, idx, idx, rule, rule, pay.nu, pay.theta_rad, pay.solver_flag, one, one, one, 10.0, 0.05, 0.0, 100.0,
              np.array([0.05, 0.05]), idx.copy(), np.empty((1, 3)), np.empty((1, 3)), np.empty(1))  # fmt: skip
