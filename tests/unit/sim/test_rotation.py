"""sim.rotation: the one home of quaternion / matrix / Euler / yaw conversions."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim import rotation as rot

ANGLE = st.floats(-math.pi + 1e-6, math.pi - 1e-6)
PITCH = st.floats(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3)


def matrix(t):
    return np.array(t).reshape(3, 3)


@settings(deadline=None)
@given(yaw=ANGLE)
def test_yaw_round_trip_and_level(yaw):
    q = rot.quat_from_yaw(yaw)
    assert q[1] == 0.0 and q[2] == 0.0
    assert rot.yaw_from_quat(*q) == pytest.approx(yaw, abs=1e-12)
    assert np.array_equal(rot.quat_wxyz_from_yaw(yaw), np.array(q))
    assert rot.yaw_of_quat_wxyz(np.array(q)) == rot.yaw_from_quat(*q)


@settings(max_examples=200, deadline=None)
@given(roll=ANGLE, pitch=PITCH, yaw=ANGLE)
def test_euler_quat_matrix_agree(roll, pitch, yaw):
    q = rot.quat_from_euler(roll, pitch, yaw)
    assert q[0] >= 0.0
    assert math.sqrt(sum(v * v for v in q)) == pytest.approx(1.0, abs=1e-15)
    m = matrix(rot.rot_from_euler(roll, pitch, yaw))
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(m) == pytest.approx(1.0, abs=1e-14)
    assert np.allclose(matrix(rot.rot_from_quat(*q)), m, atol=1e-14)
    assert np.array_equal(rot.rot_of_quat_wxyz(np.array(q)), matrix(rot.rot_from_quat(*q)))
    assert np.allclose(rot.euler_from_quat(*q), (roll, pitch, yaw), atol=1e-9)
    assert rot.euler_of_quat_wxyz(np.array(q)) == rot.euler_from_quat(*q)
    assert rot.yaw_from_quat(*q) == rot.euler_from_quat(*q)[2]


def test_conventions_body_frd_to_ned():
    # heading east: body x (forward) points east
    m = matrix(rot.rot_from_quat(*rot.quat_from_yaw(math.pi / 2)))
    assert np.allclose(m @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    # nose up by 0.3 rad: body x gains an upward (negative down) component
    m = matrix(rot.rot_from_euler(0.0, 0.3, 0.0))
    assert (m @ [1.0, 0.0, 0.0])[2] == pytest.approx(-math.sin(0.3))
    # right wing down by 0.2 rad: body y gains a downward component
    m = matrix(rot.rot_from_euler(0.2, 0.0, 0.0))
    assert (m @ [0.0, 1.0, 0.0])[2] == pytest.approx(math.sin(0.2))


@pytest.mark.parametrize(
    ("axis", "angle"),
    [((1, 0, 0), 3.1), ((0, 1, 0), 3.1), ((0, 0, 1), 3.1), ((1, 1, 0), 2.9), ((0.2, -0.3, 0.9), 0.4)],
)
def test_quat_from_rot_every_shepperd_branch(axis, angle):
    u = np.array(axis, dtype=float)
    u /= np.linalg.norm(u)
    q = np.array([math.cos(angle / 2), *(math.sin(angle / 2) * u)])
    back = np.array(rot.quat_from_rot(*rot.rot_from_quat(*q)))
    assert back[0] >= 0.0
    assert np.allclose(back, q if q[0] >= 0 else -q, atol=1e-12)


def test_pitch_is_clamped_at_the_poles():
    r, p, y = rot.euler_from_quat(math.sqrt(0.5), 0.0, math.sqrt(0.5) * (1 + 1e-15), 0.0)
    assert p == pytest.approx(math.pi / 2)
    assert math.isfinite(r) and math.isfinite(y)


def test_python_wrappers_give_the_kernels_bits():
    rng = np.random.default_rng(3)
    for q in rng.normal(size=(2000, 4)):
        q /= np.linalg.norm(q)
        assert rot.yaw_of_quat_wxyz(q) == rot.yaw_from_quat(*q)
        assert rot.euler_of_quat_wxyz(q) == rot.euler_from_quat(*q)
        assert np.array_equal(rot.rot_of_quat_wxyz(q), matrix(rot.rot_from_quat(*q)))
        y = float(q[0]) * 4.0
        assert np.array_equal(rot.quat_wxyz_from_yaw(y), np.array(rot.quat_from_yaw(y)))
