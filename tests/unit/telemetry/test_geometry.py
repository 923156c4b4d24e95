"""Pure geometry of the Rerun recorder: attitudes NED/FRD -> game ENU/FLU, arcs, wireframes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perimeter_mav.telemetry import geometry as geo


def _yaw_ned_wxyz(yaw_rad: float) -> np.ndarray:
    """Body FRD -> NED for a level vehicle heading ``yaw`` (clockwise from north)."""
    return np.array([math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])


@pytest.mark.parametrize(
    ("yaw_ned_rad", "forward_enu"),
    [(0.0, [0.0, 1.0, 0.0]), (math.pi / 2, [1.0, 0.0, 0.0]), (math.pi, [0.0, -1.0, 0.0])],
)
def test_level_heading_maps_forward_and_up(yaw_ned_rad: float, forward_enu: list[float]) -> None:
    q = geo.ned_frd_to_game_flu_xyzw(_yaw_ned_wxyz(yaw_ned_rad)[None, :])
    fwd = geo.rotate_by_xyzw(q, np.array([[1.0, 0.0, 0.0]]))[0]
    up = geo.rotate_by_xyzw(q, np.array([[0.0, 0.0, 1.0]]))[0]
    left = geo.rotate_by_xyzw(q, np.array([[0.0, 1.0, 0.0]]))[0]
    np.testing.assert_allclose(fwd, forward_enu, atol=1e-12)
    np.testing.assert_allclose(up, [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(left, np.cross([0.0, 0.0, 1.0], forward_enu), atol=1e-12)


def test_missing_or_degenerate_attitude_is_identity() -> None:
    q = geo.ned_frd_to_game_flu_xyzw(np.array([[np.nan] * 4, [0.0] * 4]))
    np.testing.assert_allclose(q, [[0, 0, 0, 1], [0, 0, 0, 1]])


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1))
def test_converted_attitude_is_the_same_rotation_in_game_axes(q_list: list[float]) -> None:
    """For any attitude: a body FRD vector v seen in NED, mapped to ENU, equals the FLU vector rotated."""
    q = np.array(q_list) / np.linalg.norm(q_list)
    v_frd = np.array([0.3, -0.7, 0.2])
    w, x, y, z = q
    R_ned_frd = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    ned_to_enu = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    expected = ned_to_enu @ R_ned_frd @ v_frd
    v_flu = v_frd * np.array([1.0, -1.0, -1.0])
    got = geo.rotate_by_xyzw(geo.ned_frd_to_game_flu_xyzw(q[None, :]), v_flu[None, :])[0]
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_yaw_quaternion() -> None:
    q = geo.yaw_to_xyzw(np.array([math.pi / 2]))
    np.testing.assert_allclose(geo.rotate_by_xyzw(q, np.array([[1.0, 0, 0]]))[0], [0, 1, 0], atol=1e-12)


def test_great_circle_arcs_lie_on_the_sphere_and_join_the_ends() -> None:
    R = 3.0
    start = np.array([[R, 0.0, 0.0], [0.0, 0.0, R], [1.0, 1.0, 1.0]])
    end = np.array([[0.0, R, 0.0], [R, 0.0, 0.0], [1.0, 1.0, 1.0]])  # the last one: equal directions
    arcs = geo.great_circle_arcs_m(start, end, R, n=9)
    assert arcs.shape == (3, 9, 3)
    np.testing.assert_allclose(np.linalg.norm(arcs, axis=2), R, rtol=1e-12)
    np.testing.assert_allclose(arcs[:2, 0], start[:2], atol=1e-12)
    np.testing.assert_allclose(arcs[:2, -1], end[:2], atol=1e-12)
    # the first arc is a quarter of the equator: the midpoint at 45 degrees
    np.testing.assert_allclose(arcs[0, 4], [R / math.sqrt(2), R / math.sqrt(2), 0.0], atol=1e-12)
    assert np.isfinite(arcs).all()


def test_wireframes() -> None:
    R = 10.0
    for strip in geo.hemisphere_wireframe_m(R):
        np.testing.assert_allclose(np.linalg.norm(strip, axis=1), R, rtol=1e-12)
        assert (strip[:, 2] >= -1e-12).all()
    c = geo.circle_m(4.0, 1.5, n=8)
    np.testing.assert_allclose(np.hypot(c[:, 0], c[:, 1]), 4.0)
    np.testing.assert_allclose(c[0], c[-1], atol=1e-12)
    fence = geo.fence_wireframe_m(20.0, 5.0, n_posts=4)
    assert len(fence) == 6 and fence[1][0, 2] == 5.0


@pytest.mark.parametrize("end", [[-3.0, 0.0, 0.0], [-3.0, 0.05, 0.0], [-2.9, -0.5, 0.2]])
def test_arcs_between_nearly_antipodal_directions(end: list[float]) -> None:
    R = 3.0
    start = np.array([[R, 0.0, 0.0]])
    arcs = geo.great_circle_arcs_m(start, np.array([end]), R, n=13)
    assert np.isfinite(arcs).all()
    np.testing.assert_allclose(np.linalg.norm(arcs, axis=2), R, rtol=1e-12)
    np.testing.assert_allclose(arcs[0, 0], start[0], atol=1e-12)
    np.testing.assert_allclose(arcs[0, -1], R * np.array(end) / np.linalg.norm(end), atol=1e-9)
    steps = np.linalg.norm(np.diff(arcs[0], axis=0), axis=1)
    assert steps.max() < 0.5 * math.pi * R / 2  # no jump through the sphere
