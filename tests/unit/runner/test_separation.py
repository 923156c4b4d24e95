"""Defenders' separation (perimeter_mav.runner.separation): kinematic flights on the hemisphere."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perimeter_mav.game.frames import spherical_to_cartesian
from perimeter_mav.runner.separation import SeparationRule, capturing, deconflict

R = 10.0
DT = 0.05


def great_circle_velocity(pos, goal, speed):
    """Tangent velocity at ``pos`` toward ``goal`` along their great circle, at ``speed``."""
    p_hat = pos / np.linalg.norm(pos)
    g_hat = goal / np.linalg.norm(goal)
    t = g_hat - float(g_hat.dot(p_hat)) * p_hat
    n = np.linalg.norm(t)
    arc = R * math.atan2(n, float(g_hat.dot(p_hat)))
    return np.zeros(3) if n < 1e-9 else min(speed, arc / DT) * t / n


def fly(starts, goals, speeds, rule, steps=400):
    """Each defender toward its goal on the sphere, commands deconflicted; returns the minimum distance."""
    pos = np.array(starts, dtype=float)
    d_min = math.inf
    for _ in range(steps):
        vel = np.array([great_circle_velocity(p, g, v) for p, g, v in zip(pos, goals, speeds, strict=True)])
        if rule is not None:
            vel, _ = deconflict(pos, vel, rule)
        pos = pos + vel * DT
        pos = R * pos / np.linalg.norm(pos, axis=1)[:, None]  # on the sphere (the runner's radial pull)
        for i in range(len(pos)):
            for j in range(i + 1, len(pos)):
                d_min = min(d_min, float(np.linalg.norm(pos[i] - pos[j])))
    return d_min, pos


def test_two_defenders_whose_geodesics_cross_keep_their_distance():
    # head-on along the same meridian plane, and crossing at right angles over the top
    a, b = spherical_to_cartesian(0.0, 0.3, R), spherical_to_cartesian(math.pi, 0.3, R)
    c, d = spherical_to_cartesian(math.pi / 2, 0.3, R), spherical_to_cartesian(-math.pi / 2, 0.3, R)
    starts, goals = [a, c], [b, d]
    crossing, _ = fly(starts, goals, [1.0, 1.0], None)
    assert crossing < 0.5  # without the rule they meet near the top
    rule = SeparationRule(min_distance_m=2.0, margin_m=0.0, horizon_s=1.0)
    kept, end = fly(starts, goals, [1.0, 1.0], rule, steps=800)
    assert kept >= 2.0 * 0.97  # the integration's own step is the only slack
    assert all(np.linalg.norm(p - g) < 0.5 for p, g in zip(end, goals, strict=True))  # both got there
    head_on, end = fly([a, b], [b, a], [1.0, 1.0], rule, steps=1200)
    assert head_on >= 2.0 * 0.97
    # nose to nose they would stop for good; keeping right, they go round each other and arrive
    assert all(np.linalg.norm(p - g) < 0.5 for p, g in zip(end, [b, a], strict=True))


def test_the_rule_changes_nothing_while_the_defenders_are_apart():
    pos = np.array([spherical_to_cartesian(0.0, 0.2, R), spherical_to_cartesian(2.0, 0.2, R)])
    vel = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    out, acted = deconflict(pos, vel, SeparationRule(min_distance_m=2.0, margin_m=0.0, horizon_s=1.0))
    assert acted == [] and np.array_equal(out, vel)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-math.pi, math.pi), st.floats(0.05, 1.4)), min_size=2, max_size=4),
    st.lists(st.tuples(st.floats(-math.pi, math.pi), st.floats(0.0, 1.4)), min_size=4, max_size=4),
    st.floats(0.3, 1.5),
)
def test_defenders_that_start_apart_never_come_closer_than_the_minimum(starts, goals, speed):
    rule = SeparationRule(min_distance_m=1.5, margin_m=0.0, horizon_s=1.0)
    p0 = [spherical_to_cartesian(psi, phi, R) for psi, phi in starts]
    gaps = [np.linalg.norm(p - q) for i, p in enumerate(p0) for q in p0[i + 1 :]]
    if min(gaps) < rule.min_distance_m + 0.1:
        return  # the rule keeps a gap, it does not promise to open one at once
    g = [spherical_to_cartesian(psi, phi, R) for psi, phi in goals[: len(p0)]]
    kept, _ = fly(p0, g, [speed] * len(p0), rule, steps=200)
    # one integration step may overshoot by at most the closing allowed over it (the rule is exact for
    # the commanded velocities; the sphere's curvature adds a second-order term)
    assert kept >= rule.min_distance_m - 2 * speed * DT * 0.2


FLOOR = 0.15  # a team game's floor at R = 10 m (0.6 x the base tolerance)


def along_base_velocity(pos, goal_azimuth, speed):
    """Horizontal velocity along the base circle toward ``goal_azimuth``, at ``speed``."""
    az = math.atan2(pos[1], pos[0])
    d = goal_azimuth - az
    v = min(speed, abs(d) * R / DT)
    return v * math.copysign(1.0, d) * np.array([-math.sin(az), math.cos(az), 0.0])


def race_to_the_azimuth(first):
    """A defender on its floor runs along the base to an intruder's azimuth (0) while another descends onto
    the same point from 0.15 rad beyond it; the first's arrival within 0.5 m (s) and the pair's closest."""
    a = spherical_to_cartesian(-0.3, math.asin(FLOOR / R), R)
    b = spherical_to_cartesian(0.15, 0.35, R)
    b_goal = spherical_to_cartesian(0.0, math.asin(FLOOR / R), R)
    rule = SeparationRule()  # 2 m, kept with the 1 m margin
    closest, arrived = math.inf, None
    for n in range(400):
        vel = np.array([along_base_velocity(a, 0.0, 1.0), great_circle_velocity(b, b_goal, 1.0)])
        wanted = vel[0].copy()
        vel, _ = deconflict(np.array([a, b]), vel, rule, floor_m=FLOOR, first=first)
        if first is not None and first[0] and not first[1]:
            assert np.array_equal(vel[0], wanted)  # the one that goes first keeps its command
        a, b = a + vel[0] * DT, b + vel[1] * DT
        a[2], b[2] = max(a[2], FLOOR), max(b[2], FLOOR)
        a, b = R * a / np.linalg.norm(a), R * b / np.linalg.norm(b)
        closest = min(closest, float(np.linalg.norm(a - b)))
        if arrived is None and R * abs(math.atan2(a[1], a[0])) <= 0.5:
            arrived = (n + 1) * DT
    return arrived, closest


def test_a_defender_low_at_its_capture_goes_first_and_the_other_gives_way():
    # alone it covers the 2.5 m to within 0.5 m of the azimuth in 2.5 s at 1 m/s: so it does when it goes first
    arrived, closest = race_to_the_azimuth([True, False])
    assert arrived == pytest.approx(2.5)
    assert closest >= 2.0
    # sharing (as both do when neither or both are low) it yields half and arrives more than a second late:
    # the capture a team game's defender had in hand slips (docs/teams.md, "On vehicles")
    shared, closest = race_to_the_azimuth(None)
    assert shared > arrived + 1.0
    assert closest >= 2.0
    # both first is the same as neither
    assert race_to_the_azimuth([True, True])[0] == shared


def test_capturing_is_low_against_an_intruder_it_can_capture():
    pos = np.array([[10.0, 0.0, 0.4], [0.0, 10.0, 0.6], [-10.0, 0.0, 0.1], [0.0, -10.0, 0.2]])
    assert capturing(pos, [0, 1, None, 2], low_m=0.5) == [True, False, False, True]
    no = np.array([[True, True, True], [True, True, True], [True, True, True], [True, True, False]])
    assert capturing(pos, [0, 1, None, 2], low_m=0.5, can_capture=no) == [True, False, False, False]
