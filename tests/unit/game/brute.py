"""An independent brute-force maximiser of the payoff, for checking the solvers.

It shares no formula with the solver: positions are built as 3-D vectors, the defender's target time is
the central angle between the two unit vectors (atan2 of cross and dot products), the intruder's the law of
cosines (half-angle form, exact near ``r = R``); the payoff is maximised over a dense grid on the *whole*
visible arc (both sides), and the best grid cell is refined with Brent's method on the payoff's complex-step
derivative (exact to rounding), falling back to a golden-section search on the payoff itself where the
derivative has no sign change (kinks).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq, minimize_scalar


def _payoff_complex(theta, psi, phi, r, R, v_D, v_A):
    """Payoff for complex theta (complex-step differentiable); D at azimuth 0."""
    d = np.array([math.cos(phi), 0.0, math.sin(phi)])
    b = np.array([np.cos(theta), np.sin(theta), 0.0 * theta], dtype=complex)
    dot = d[0] * b[0] + d[1] * b[1] + d[2] * b[2]
    cross = np.array([d[1] * b[2] - d[2] * b[1], d[2] * b[0] - d[0] * b[2], d[0] * b[1] - d[1] * b[0]])
    cross_norm = np.sqrt(cross[0] ** 2 + cross[1] ** 2 + cross[2] ** 2)
    gamma = np.arctan2(cross_norm.real, dot.real) + 1j * _arctan2_im(cross_norm, dot)
    # Law of cosines in half-angle form (no cancellation when r -> R): |AB|^2 = (r-R)^2 + 4rR sin^2(.../2)
    dist = np.sqrt((r - R) ** 2 + 4.0 * r * R * np.sin(0.5 * (theta - psi)) ** 2)
    return R * gamma / v_D - dist / v_A


def _arctan2_im(y, x):
    # First-order imaginary part of atan2(y, x) for complex-step arguments: d atan2 = (x dy - y dx)/(x^2+y^2).
    return (x.real * y.imag - y.real * x.imag) / (x.real**2 + y.real**2)


def payoff(theta, psi, phi, r, R, v_D=1.0, v_A=1.0):
    """Real payoff at breaching angle ``theta`` (from the defender's azimuth)."""
    return float(np.real(_payoff_complex(complex(theta), psi, phi, r, R, v_D, v_A)))


def dpayoff(theta, psi, phi, r, R, v_D=1.0, v_A=1.0, h=1e-30):
    """Complex-step derivative of the payoff."""
    return float(np.imag(_payoff_complex(complex(theta, h), psi, phi, r, R, v_D, v_A)) / h)


def brute_force(psi, phi, r, R, nu, n_grid=4001):
    """``(theta, payoff, second_best_theta_or_None)`` maximising the payoff over the visible arc."""
    v_D, v_A = 1.0, nu
    a = math.acos(R / r)
    thetas = np.linspace(psi - a, psi + a, n_grid)
    d = np.stack(
        [np.full_like(thetas, math.cos(phi)), np.zeros_like(thetas), np.full_like(thetas, math.sin(phi))]
    )
    b = np.stack([np.cos(thetas), np.sin(thetas), np.zeros_like(thetas)])
    gamma = np.arctan2(np.linalg.norm(np.cross(d.T, b.T), axis=1), np.sum(d * b, axis=0))
    dist = np.sqrt((r - R) ** 2 + 4.0 * r * R * np.sin(0.5 * (thetas - psi)) ** 2)
    p = R * gamma / v_D - dist / v_A
    k = int(np.argmax(p))
    lo = thetas[max(k - 1, 0)]
    hi = thetas[min(k + 1, n_grid - 1)]
    args = (psi, phi, r, R, v_D, v_A)
    best = thetas[k]
    if k in (0, n_grid - 1):
        best = thetas[k]
    else:
        dlo, dhi = dpayoff(lo, *args), dpayoff(hi, *args)
        if dlo > 0.0 > dhi:
            best = brentq(lambda t: dpayoff(t, *args), lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200)
        else:
            res = minimize_scalar(
                lambda t: -payoff(t, *args), bounds=(lo, hi), method="bounded", options={"xatol": 1e-12}
            )
            best = res.x if -res.fun >= p[k] else thetas[k]
    return float(best), payoff(best, *args)
