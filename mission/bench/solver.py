"""``perimeter-mav bench solver``: cost of the breaching-point solvers."""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from perimeter_mav.game import breaching


def random_configs(n: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """Random valid configurations over wide ranges: psi, phi, r, R, nu."""
    rng = np.random.default_rng(seed)
    psi = rng.uniform(-math.pi, math.pi, n)
    phi = rng.uniform(0.0, 0.5 * math.pi, n)
    R = np.exp(rng.uniform(math.log(1.0), math.log(300.0), n))
    r = R * np.exp(rng.uniform(math.log(1.001), math.log(20.0), n))
    nu = rng.uniform(0.05, 1.0, n)
    return psi, phi, r, R, nu


def run(n_vector: int = 1_000_000, n_scalar: int = 2000, repeats: int = 5) -> dict[str, float]:
    """Median µs per validated scalar solve and median ns per configuration of the vectorised solver."""
    breaching.warm_up()
    psi, phi, r, R, nu = random_configs(max(n_vector, n_scalar))
    per_call_us = []
    batch = 20
    solve = breaching.optimal_breaching
    for i in range(n_scalar):
        args = (float(psi[i]), float(phi[i]), float(r[i]), float(R[i]), float(nu[i]))
        t0 = time.perf_counter_ns()
        for _ in range(batch):
            solve(*args)
        per_call_us.append((time.perf_counter_ns() - t0) / batch / 1e3)
    vec_ns = []
    sl = slice(0, n_vector)
    breaching.solve_many(psi[:100_000], phi[:100_000], r[:100_000], R[:100_000], nu[:100_000])  # threads up
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        out = breaching.solve_many(psi[sl], phi[sl], r[sl], R[sl], nu[sl])
        vec_ns.append((time.perf_counter_ns() - t0) / n_vector)
    idx = np.arange(0, n_vector, max(n_vector // 500, 1))
    max_dev = max(
        abs(
            solve(float(psi[i]), float(phi[i]), float(r[i]), float(R[i]), float(nu[i]))[0]
            - float(out.theta_rad[i])
        )
        for i in idx
    )
    return {
        "scalar_solve_us": statistics.median(per_call_us),
        "vector_solve_ns": statistics.median(vec_ns),
        "vector_configs": float(n_vector),
        "scalar_vs_vector_max_abs_rad": float(max_dev),
    }
