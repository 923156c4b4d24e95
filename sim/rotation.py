"""Rotations, in one place: quaternion, rotation matrix, ZYX Euler angles and heading (yaw).

Conventions (docs/architecture.md, "Vehicle frames"): quaternions are scalar-first ``[w, x, y, z]``
and rotate body FRD vectors into the local NED frame; rotation matrices are row-major 9-tuples
``(r00, r01, r02, r10, ..., r22)`` of that same body -> NED rotation; Euler angles are ZYX (yaw about
down, then pitch, then roll), radians; yaw is the heading from north toward east.

The functions on scalars are numba kernels, so the physics kernels call them (and LLVM inlines them);
the ``*_wxyz`` functions are array conveniences for plain Python that run the same functions' Python
source (``python_impl``: numba's dispatch would cost more than the arithmetic). Every formula keeps its
operation order: the models' results are bit-for-bit those of the copies this module replaced.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sim.dynamics.jitcache import kernel, python_impl

__all__ = [
    "euler_from_quat",
    "euler_of_quat_wxyz",
    "quat_from_euler",
    "quat_from_rot",
    "quat_from_yaw",
    "quat_wxyz_from_yaw",
    "rot_from_euler",
    "rot_from_quat",
    "rot_of_quat_wxyz",
    "yaw_from_quat",
    "yaw_of_quat_wxyz",
]

Rot = tuple[float, float, float, float, float, float, float, float, float]
Quat = tuple[float, float, float, float]


@kernel
def yaw_from_quat(qw: float, qx: float, qy: float, qz: float) -> float:
    """Heading (rad, (-pi, pi]) of the body x axis of a unit quaternion (the ZYX yaw)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@kernel
def quat_from_yaw(yaw_rad: float) -> Quat:
    """The level attitude with heading ``yaw_rad`` (rad) as a unit quaternion ``(w, x, y, z)``."""
    return (math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad))


@kernel
def rot_from_quat(qw: float, qx: float, qy: float, qz: float) -> Rot:
    """The rotation matrix (body -> NED, row-major 9-tuple) of a unit quaternion."""
    return (
        1.0 - 2.0 * (qy * qy + qz * qz),
        2.0 * (qx * qy - qw * qz),
        2.0 * (qx * qz + qw * qy),
        2.0 * (qx * qy + qw * qz),
        1.0 - 2.0 * (qx * qx + qz * qz),
        2.0 * (qy * qz - qw * qx),
        2.0 * (qx * qz - qw * qy),
        2.0 * (qy * qz + qw * qx),
        1.0 - 2.0 * (qx * qx + qy * qy),
    )


@kernel
def rot_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Rot:
    """The rotation matrix (body -> NED, row-major 9-tuple) of ZYX Euler angles (rad)."""
    cph = math.cos(roll_rad)
    sph = math.sin(roll_rad)
    cth = math.cos(pitch_rad)
    sth = math.sin(pitch_rad)
    cps = math.cos(yaw_rad)
    sps = math.sin(yaw_rad)
    return (
        cth * cps,
        sph * sth * cps - cph * sps,
        cph * sth * cps + sph * sps,
        cth * sps,
        sph * sth * sps + cph * cps,
        cph * sth * sps - sph * cps,
        -sth,
        sph * cth,
        cph * cth,
    )


@kernel
def quat_from_rot(
    m00: float, m01: float, m02: float, m10: float, m11: float, m12: float, m20: float, m21: float, m22: float
) -> Quat:
    """The unit quaternion ``(w, x, y, z)``, ``w >= 0``, of a rotation matrix (Shepperd's method, normalised)."""
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        qw = 0.25 * s
        qx = (m21 - m12) / s
        qy = (m02 - m20) / s
        qz = (m10 - m01) / s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        qw = (m21 - m12) / s
        qx = 0.25 * s
        qy = (m01 + m10) / s
        qz = (m02 + m20) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        qw = (m02 - m20) / s
        qx = (m01 + m10) / s
        qy = 0.25 * s
        qz = (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        qw = (m10 - m01) / s
        qx = (m02 + m20) / s
        qy = (m12 + m21) / s
        qz = 0.25 * s
    if qw < 0.0:
        qw = -qw
        qx = -qx
        qy = -qy
        qz = -qz
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return (qw / n, qx / n, qy / n, qz / n)


@kernel
def euler_from_quat(qw: float, qx: float, qy: float, qz: float) -> tuple[float, float, float]:
    """ZYX Euler angles ``(roll, pitch, yaw)`` (rad) of a unit quaternion; pitch in [-pi/2, pi/2]."""
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
    return roll, pitch, yaw_from_quat(qw, qx, qy, qz)


@kernel
def quat_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """The unit quaternion ``(w, x, y, z)``, ``w >= 0``, of ZYX Euler angles (rad)."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = rot_from_euler(roll_rad, pitch_rad, yaw_rad)
    return quat_from_rot(m00, m01, m02, m10, m11, m12, m20, m21, m22)


_yaw_py = python_impl(yaw_from_quat)
_euler_py = python_impl(euler_from_quat)
_rot_py = python_impl(rot_from_quat)
_quat_yaw_py = python_impl(quat_from_yaw)


def yaw_of_quat_wxyz(q_wxyz: NDArray[np.float64]) -> float:
    """:func:`yaw_from_quat` of a ``(4,)`` array ``[w, x, y, z]``."""
    w, x, y, z = q_wxyz.tolist()
    return _yaw_py(w, x, y, z)


def euler_of_quat_wxyz(q_wxyz: NDArray[np.float64]) -> tuple[float, float, float]:
    """:func:`euler_from_quat` of a ``(4,)`` array ``[w, x, y, z]``: ``(roll, pitch, yaw)`` (rad)."""
    w, x, y, z = q_wxyz.tolist()
    return _euler_py(w, x, y, z)


def rot_of_quat_wxyz(q_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`rot_from_quat` of a ``(4,)`` array ``[w, x, y, z]`` as a new ``(3, 3)`` array (body FRD -> NED)."""
    w, x, y, z = q_wxyz.tolist()
    return np.array(_rot_py(w, x, y, z), dtype=np.float64).reshape(3, 3)


def quat_wxyz_from_yaw(yaw_rad: float) -> NDArray[np.float64]:
    """:func:`quat_from_yaw` as a new ``(4,)`` float64 array ``[w, x, y, z]``."""
    return np.array(_quat_yaw_py(float(yaw_rad)), dtype=np.float64)
