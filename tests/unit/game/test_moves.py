"""Algorithms 1-3: the geometric conditions (i)-(iii) behind eq. (9), clamping, and the joint step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perimeter_mav.game import (
    GameInputError,
    breaching_point,
    move_defender_arc,
    move_defender_eq9,
    move_intruder,
)
from perimeter_mav.game.frames import defender_position, great_circle_angle, intruder_position
from perimeter_mav.game.moves import strategy_step


@settings(max_examples=300, deadline=None)
@given(
    psi_d=st.floats(-math.pi, math.pi),
    phi_d=st.floats(0.01, math.pi / 2 - 0.01),
    dtheta=st.floats(-3.0, 3.0).filter(lambda x: abs(x) > 1e-3),
    R=st.floats(1.0, 300.0),
    frac=st.floats(1e-4, 0.5),
)
def test_eq9_satisfies_conditions_i_ii_iii(psi_d, phi_d, dtheta, R, frac):
    theta_star = psi_d + dtheta
    d = defender_position(psi_d, phi_d, R)
    b = breaching_point(theta_star, R)
    dl = frac * float(np.linalg.norm(b - d))  # shorter than the chord to B: no clamping
    dp = move_defender_eq9(psi_d, phi_d, theta_star, R, dl)
    assert np.linalg.norm(dp) == pytest.approx(R, rel=1e-12)  # (i) on the hemisphere
    assert np.linalg.norm(dp - d) == pytest.approx(dl, rel=1e-9, abs=1e-12)  # (ii) chord dl from D
    normal = np.cross(d, b)
    assert abs(float(normal @ dp)) <= 1e-9 * R * R * R  # (iii) in the plane OBD
    assert dp[2] >= 0.0
    # ... and it is the solution toward B, not away from it
    assert great_circle_angle(dp, b) < great_circle_angle(d, b)


@settings(max_examples=200, deadline=None)
@given(
    psi_d=st.floats(-math.pi, math.pi),
    phi_d=st.floats(0.0, math.pi / 2),
    theta_star=st.floats(-math.pi, math.pi),
    R=st.floats(1.0, 300.0),
    frac=st.floats(1e-4, 0.99),
)
def test_arc_step_has_exact_arc_length_toward_b(psi_d, phi_d, theta_star, R, frac):
    d = defender_position(psi_d, phi_d, R)
    b = breaching_point(theta_star, R)
    gamma = great_circle_angle(d, b)
    if gamma < 1e-6 or gamma > math.pi - 1e-6:
        return
    dl = frac * R * gamma
    dp = move_defender_arc(d, b, R, dl)
    assert np.linalg.norm(dp) == pytest.approx(R, rel=1e-12)
    assert R * great_circle_angle(d, dp) == pytest.approx(dl, rel=1e-9)
    assert R * great_circle_angle(dp, b) == pytest.approx(R * gamma - dl, rel=1e-9, abs=1e-9)


def test_eq9_and_arc_agree_to_second_order():
    R, dl = 10.0, 0.01
    d = defender_position(0.3, 0.9, R)
    b = breaching_point(1.7, R)
    chord_step = move_defender_eq9(0.3, 0.9, 1.7, R, dl)
    arc = 2 * R * math.asin(dl / (2 * R))  # the arc whose chord is dl
    arc_step = move_defender_arc(d, b, R, arc)
    assert np.linalg.norm(chord_step - arc_step) < 1e-12


def test_defender_steps_clamp_at_the_base():
    R = 10.0
    d = defender_position(0.0, 0.02, R)  # 0.2 m above the base
    b = breaching_point(0.0, R)  # right below it
    for dp in (move_defender_eq9(0.0, 0.02, 0.0, R, 1.0), move_defender_arc(d, b, R, 1.0)):
        np.testing.assert_allclose(dp, b, atol=1e-12)
        assert dp[2] == 0.0


def test_intruder_step_and_clamp_at_perimeter():
    R = 10.0
    a = intruder_position(0.5, 20.0)
    b = breaching_point(0.9, R)
    ap = move_intruder(a, 0.9, R, 0.72)
    assert np.linalg.norm(ap - a) == pytest.approx(0.72)
    assert np.linalg.norm(b - ap) == pytest.approx(np.linalg.norm(b - a) - 0.72)
    np.testing.assert_allclose(move_intruder(a, 0.9, R, 1e3), b)


def test_step_lengths_are_validated():
    with pytest.raises(GameInputError, match="dl"):
        move_defender_eq9(0.0, 0.5, 1.0, 10.0, 25.0)
    with pytest.raises(GameInputError, match="dl_prime"):
        move_intruder(np.array([20.0, 0, 0]), 0.0, 10.0, -1.0)


def test_algorithm3_moves_both_toward_the_same_breaching_point():
    R = 10.0
    d = defender_position(0.2, 0.3 * math.pi, R)
    a = intruder_position(1.1, 20.0)
    cmd = strategy_step(d, a, R=R, nu=1.0, dl=0.72, dl_prime=0.72)
    assert cmd.theta_star_abs_rad is not None
    b = breaching_point(cmd.theta_star_abs_rad, R)
    assert great_circle_angle(cmd.defender_cmd_g_m, b) < great_circle_angle(d, b)
    assert np.linalg.norm(cmd.intruder_cmd_g_m - b) == pytest.approx(np.linalg.norm(a - b) - 0.72)


def test_algorithm3_holds_once_decided():
    R = 10.0
    d = defender_position(0.4, 0.0, R)
    a = intruder_position(0.4, 15.0)
    cmd = strategy_step(d, a, R=R, nu=1.0, dl=0.72, dl_prime=0.72)
    assert cmd.theta_star_abs_rad is None
    np.testing.assert_allclose(cmd.defender_cmd_g_m, d)
    np.testing.assert_allclose(cmd.intruder_cmd_g_m, a)


_vec3 = st.lists(st.floats(-1e6, 1e6, allow_nan=False, allow_subnormal=False), min_size=3, max_size=3).map(
    lambda v: np.array(v, dtype=float)
)


@settings(max_examples=500, deadline=None)
@given(u=_vec3, v=_vec3)
def test_fast_norm_and_central_angle_are_numpys_bit_for_bit(u, v):
    """The game's fast norm and central angle give numpy's numbers exactly (the lockstep results rest on it)."""
    from perimeter_mav.game.frames import norm

    assert norm(u) == float(np.linalg.norm(u))
    assert norm(u[:2]) == float(np.linalg.norm(u[:2]))
    assert norm(u[::2]) == float(np.linalg.norm(u[::2]))  # a strided view, raveled as numpy does
    numpy_angle = math.atan2(float(np.linalg.norm(np.cross(u, v))), float(np.dot(u, v)))
    assert great_circle_angle(u, v) == numpy_angle or (
        math.isnan(numpy_angle) and math.isnan(great_circle_angle(u, v))
    )
