"""The breaching-point solvers against an independent brute-force maximisation of the payoff."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from perimeter_mav.game import GameInputError, optimal_breaching, solve, solve_many
from tests.unit.game.brute import brute_force, dpayoff, payoff

HALF_PI = math.pi / 2

configs = st.tuples(
    st.floats(-math.pi, math.pi),  # psi
    st.floats(0.0, HALF_PI),  # phi
    st.floats(1e-6, 100.0).map(lambda x: 1.0 + x),  # r / R
    st.floats(0.01, 1.0),  # nu
    st.floats(0.1, 1000.0),  # R
)


def check_against_brute(psi, phi, rr, nu, R):
    r = rr * R
    theta, beta = optimal_breaching(psi, phi, r, R, nu)
    theta_b, p_b = brute_force(psi, phi, r, R, nu)
    p_s = payoff(theta, psi, phi, r, R, 1.0, nu)
    scale = 1e-12 * (R + abs(p_b))
    # 1) global: the solver's point is never worse than the brute force's best point over the whole arc.
    assert p_s >= p_b - scale, (theta, theta_b, p_s, p_b)
    # 2) local, to 1e-9 rad: the payoff's independent (complex-step) derivative changes sign within 1e-9 rad
    #    of the solver's theta -- increasing just before it, decreasing just after it. Where theta sits on
    #    the end of its interval (the antipode, theta = pi) only the side inside the arc is checked.
    delta = 1e-9
    err = 1e-13 * R  # rounding of the derivative (terms of size R / v)
    if abs(theta) < math.pi - delta:
        assert dpayoff(theta - delta, psi, phi, r, R, 1.0, nu) >= -err, (theta, theta_b)
        assert dpayoff(theta + delta, psi, phi, r, R, 1.0, nu) <= err, (theta, theta_b)
    else:
        inner = theta - math.copysign(delta, theta)
        assert math.copysign(1.0, theta) * dpayoff(inner, psi, phi, r, R, 1.0, nu) >= -err
    # 3) the approach angle is the geometric one of the triangle O-B-A (eq. (4))
    u = theta - psi
    d = math.sqrt((rr - 1) ** 2 + 4 * rr * math.sin(u / 2) ** 2)
    assert math.cos(beta) == pytest.approx(abs(rr * math.sin(u)) / d, abs=1e-9)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(configs)
def test_scalar_solver_matches_brute_force(cfg):
    check_against_brute(*cfg)


@settings(max_examples=60, deadline=None)
@given(st.lists(configs, min_size=1, max_size=40))
def test_vectorised_solver_equals_scalar_bit_for_bit(cfgs):
    psi, phi, rr, nu, R = (np.array(c, dtype=float) for c in zip(*cfgs, strict=True))
    out = solve_many(psi, phi, rr * R, R, nu)
    for i in range(len(cfgs)):
        theta, beta = optimal_breaching(psi[i], phi[i], rr[i] * R[i], R[i], nu[i])
        assert out.theta_rad[i] == theta
        assert out.beta_rad[i] == beta


def test_vectorised_solver_matches_brute_force_on_random_batch():
    rng = np.random.default_rng(7)
    n = 300
    psi = rng.uniform(-math.pi, math.pi, n)
    phi = rng.uniform(0, HALF_PI, n)
    rr = np.exp(rng.uniform(math.log(1.0001), math.log(50), n))
    nu = rng.uniform(0.05, 1, n)
    R = np.exp(rng.uniform(0, math.log(300), n))
    out = solve_many(psi, phi, rr * R, R, nu)
    for i in range(n):
        tb, _ = brute_force(psi[i], phi[i], rr[i] * R[i], R[i], nu[i])
        assert abs(out.theta_rad[i] - tb) <= 1e-9


def test_broadcasting_and_shape():
    psi = np.linspace(-1, 1, 12).reshape(3, 4)
    out = solve_many(psi, 0.3, 20.0, 10.0, 1.0)
    assert out.theta_rad.shape == (3, 4)
    assert out.theta_rad[1, 2] == optimal_breaching(psi[1, 2], 0.3, 20.0, 10.0, 1.0)[0]


def test_paper_configuration_satisfies_governing_equations():
    R, r, psi, phi, nu = 10.0, 20.0, 0.9, 0.3 * math.pi, 1.0
    theta, beta = optimal_breaching(psi, phi, r, R, nu)
    # eq. (1)
    eq1 = math.acos(
        nu * math.cos(phi) * math.sin(theta) / math.sqrt(1 - math.cos(phi) ** 2 * math.cos(theta) ** 2)
    )
    assert beta == pytest.approx(eq1, abs=1e-12)
    # eq. (4) with R
    assert theta == pytest.approx(psi - beta + math.acos(R * math.cos(beta) / r), abs=1e-12)
    assert theta > psi  # the intruder breaches away from the defender


def test_negative_psi_is_the_mirror_image():
    for psi in (0.1, 0.9, 2.5, math.pi - 1e-9):
        t_pos, b_pos = optimal_breaching(psi, 0.7, 25.0, 10.0, 0.8)
        t_neg, b_neg = optimal_breaching(-psi, 0.7, 25.0, 10.0, 0.8)
        assert t_neg == -t_pos
        assert b_neg == b_pos


def test_psi_is_wrapped():
    assert optimal_breaching(0.9 + 2 * math.pi, 0.7, 25.0, 10.0, 0.8)[0] == pytest.approx(
        optimal_breaching(0.9, 0.7, 25.0, 10.0, 0.8)[0], abs=1e-12
    )


def test_dispersal_surface_two_symmetric_maxima():
    # Low defender: nu cot(phi) > r/(r-R): theta = 0 is a payoff minimum, two symmetric maxima exist.
    R, r, phi, nu = 10.0, 20.0, 0.2, 1.0
    assert nu / math.tan(phi) > r / (r - R)
    sol = solve(0.0, phi, r, R, nu)
    assert sol.dispersal
    assert sol.theta_rad > 0
    p0 = payoff(0.0, 0.0, phi, r, R, 1.0, nu)
    assert payoff(sol.theta_rad, 0.0, phi, r, R, 1.0, nu) > p0  # theta = 0 (a root of eqs. 1, 4) is worse
    assert payoff(-sol.theta_rad, 0.0, phi, r, R, 1.0, nu) == pytest.approx(sol.payoff_s, abs=1e-12)
    assert dpayoff(0.0, 0.0, phi, r, R, 1.0, nu) == pytest.approx(0.0, abs=1e-12)
    tb, _ = brute_force(0.0, phi, r, R, nu)
    assert abs(tb) == pytest.approx(sol.theta_rad, abs=1e-9)


def test_dispersal_surface_straight_in_when_defender_is_high():
    R, r, phi, nu = 10.0, 20.0, 1.2, 1.0
    assert nu / math.tan(phi) <= r / (r - R)
    sol = solve(0.0, phi, r, R, nu)
    assert not sol.dispersal
    assert sol.theta_rad == 0.0
    assert sol.beta_rad == pytest.approx(HALF_PI)
    tb, _ = brute_force(0.0, phi, r, R, nu)
    assert abs(tb) < 1e-7


def test_defender_at_the_top():
    for psi in (0.0, 0.4, -2.0):
        theta, beta = optimal_breaching(psi, HALF_PI, 30.0, 10.0, 0.7)
        assert theta == pytest.approx(psi)
        assert beta == pytest.approx(HALF_PI)


def test_defender_on_the_base_gives_the_planar_result():
    for nu in (0.3, 0.6, 0.95):
        theta, beta = optimal_breaching(0.8, 0.0, 40.0, 10.0, nu)
        assert beta == pytest.approx(math.acos(nu), abs=1e-12)
        assert theta == pytest.approx(0.8 - math.acos(nu) + math.acos(10.0 * nu / 40.0), abs=1e-12)
        tb, _ = brute_force(0.8, 0.0, 40.0, 10.0, nu)
        assert theta == pytest.approx(tb, abs=1e-9)


def test_defender_on_the_base_clamps_at_the_antipode():
    # Intruder nearly opposite: the planar root would pass theta = pi; the antipode itself is the maximum.
    theta, _ = optimal_breaching(3.0, 0.0, 40.0, 10.0, 0.5)
    assert theta == pytest.approx(math.pi)
    tb, _ = brute_force(3.0, 0.0, 40.0, 10.0, 0.5)
    assert abs(math.remainder(tb - theta, 2 * math.pi)) < 1e-6


def test_intruder_just_outside_the_perimeter():
    R = 10.0
    for eps in (1e-3, 1e-6, 1e-9):
        r = R * (1 + eps)
        theta, _ = optimal_breaching(0.7, 0.5, r, R, 1.0)
        assert abs(theta - 0.7) <= math.acos(R / r) + 1e-15  # on the visible arc
        tb, _ = brute_force(0.7, 0.5, r, R, 1.0)
        assert theta == pytest.approx(tb, abs=1e-9)


def test_nu_equal_one_and_defender_on_base_is_the_tangent_point():
    theta, beta = optimal_breaching(0.5, 0.0, 20.0, 10.0, 1.0)
    assert beta == pytest.approx(0.0, abs=1e-7)
    assert theta == pytest.approx(0.5 + math.acos(0.5), abs=1e-12)


def test_breaching_point_is_always_visible():
    rng = np.random.default_rng(3)
    n = 20000
    psi = rng.uniform(-math.pi, math.pi, n)
    rr = 1 + rng.exponential(0.5, n)
    out = solve_many(psi, rng.uniform(0, HALF_PI, n), rr * 5.0, 5.0, rng.uniform(0.01, 1, n))
    gap = np.abs(np.remainder(out.theta_rad - psi + math.pi, 2 * math.pi) - math.pi)
    assert np.all(gap <= np.arccos(1 / rr) + 1e-12)
    assert np.all(np.abs(out.theta_rad) <= math.pi)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"r": 10.0}, "r"),
        ({"r": 5.0}, "r"),
        ({"R": 0.0}, "R"),
        ({"R": -1.0}, "R"),
        ({"nu": 0.0}, "nu"),
        ({"nu": 1.5}, "nu"),
        ({"phi": -0.1}, "phi"),
        ({"phi": 2.0}, "phi"),
        ({"psi": float("nan")}, "psi"),
        ({"phi": float("inf")}, "phi"),
        ({"nu": float("nan")}, "nu"),
        ({"R": float("inf")}, "R"),
    ],
)
def test_invalid_input_raises_typed_error_naming_the_argument(kwargs, name):
    args = {"psi": 0.5, "phi": 0.5, "r": 20.0, "R": 10.0, "nu": 1.0} | kwargs
    with pytest.raises(GameInputError) as info:
        solve(**args)
    assert info.value.name == name
    assert name in str(info.value) and "must be" in str(info.value)
    arr = {k: np.array([v, v]) for k, v in args.items()}
    with pytest.raises(GameInputError) as info:
        solve_many(**arr)
    assert info.value.name == f"{name}[0]"


def test_target_times_and_payoff_are_geometric():
    sol = solve(0.9, 0.3 * math.pi, 20.0, 10.0, 0.5, v_D=2.0)
    d = np.array([math.cos(0.3 * math.pi), 0.0, math.sin(0.3 * math.pi)])
    b = np.array([math.cos(sol.theta_rad), math.sin(sol.theta_rad), 0.0])
    arc = 10.0 * math.acos(float(d @ b))
    a = np.array([20 * math.cos(0.9), 20 * math.sin(0.9), 0.0])
    assert sol.tau_defender_s == pytest.approx(arc / 2.0, rel=1e-12)
    assert sol.tau_intruder_s == pytest.approx(float(np.linalg.norm(10 * b - a)) / 1.0, rel=1e-12)
    assert sol.payoff_s == pytest.approx(sol.tau_defender_s - sol.tau_intruder_s, abs=1e-12)


def test_validate_config_fast_path_keeps_every_check():
    """Five finite floats take the fast path; anything else is still checked argument by argument."""
    from perimeter_mav.game.breaching import validate_config

    assert validate_config(0.5, 0.5, 20.0, 10.0, 1.0) == (0.5, 0.5, 20.0, 10.0, 1.0)
    assert validate_config(np.float64(0.5), 0.5, 20, 10.0, 1) == (0.5, 0.5, 20.0, 10.0, 1.0)  # converted
    assert all(type(v) is float for v in validate_config(np.float64(0.5), 0.5, 20, 10.0, 1))
    # finite, but the sum overflows: the checks one by one let it through
    assert validate_config(1e308, 0.5, 1.7e308, 10.0, 1.0)[2] == 1.7e308
    for bad, name in (((True, 0.5, 20.0, 10.0, 1.0), "psi"), ((0.5, 0.5, float("-inf"), 10.0, 1.0), "r")):
        with pytest.raises(GameInputError) as info:
            validate_config(*bad)
        assert info.value.name == name
