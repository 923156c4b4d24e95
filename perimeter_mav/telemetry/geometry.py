"""Pure numpy geometry the Rerun recorder draws: wireframes, arcs, body attitudes. No rerun import.

Everything is in the game frame G (ENU about the hemisphere's centre, z up, metres), see
``docs/architecture.md``. Quaternions handed to Rerun are scalar-last ``[x, y, z, w]``; the vehicles' own
(MAVLink) quaternions are scalar-first ``[w, x, y, z]``, body FRD -> local NED.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# Body sizes (length x width x height, metres) of the simulated airframes.
QUAD_SIZE_M = (0.735, 0.735, 0.2)  # the defender quadrotor, rotor tip to rotor tip
ROVER_SIZE_M = (0.5, 0.35, 0.25)  # the ground intruder

_S = 1.0 / math.sqrt(2.0)
# NED -> ENU is a proper rotation: 180 deg about (1, 1, 0) / sqrt(2); FLU -> FRD is 180 deg about x.
_Q_ENU_FROM_NED_WXYZ = np.array([0.0, _S, _S, 0.0])
_Q_FRD_FROM_FLU_WXYZ = np.array([0.0, 1.0, 0.0, 0.0])


def circle_m(radius_m: float, z_m: float = 0.0, n: int = 96) -> FloatArray:
    """(n + 1, 3) closed horizontal circle about the z axis at height ``z_m``."""
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    return np.stack([radius_m * np.cos(a), radius_m * np.sin(a), np.full_like(a, z_m)], axis=1)


def hemisphere_wireframe_m(
    R_m: float, n_meridians: int = 12, n_parallels: int = 5, n: int = 48
) -> list[FloatArray]:
    """Meridians (base to top) and parallels (above the base circle) of the upper hemisphere of radius R."""
    strips: list[FloatArray] = []
    phi = np.linspace(0.0, 0.5 * math.pi, n // 2 + 1)
    for k in range(n_meridians):
        psi = 2.0 * math.pi * k / n_meridians
        strips.append(
            R_m * np.stack([np.cos(phi) * math.cos(psi), np.cos(phi) * math.sin(psi), np.sin(phi)], axis=1)
        )
    for j in range(1, n_parallels + 1):
        phi_j = 0.5 * math.pi * j / (n_parallels + 1)
        strips.append(circle_m(R_m * math.cos(phi_j), R_m * math.sin(phi_j), n))
    return strips


def fence_wireframe_m(radius_m: float, altitude_m: float, n_posts: int = 8) -> list[FloatArray]:
    """The scenario's cylindrical fence: ground and ceiling circles and ``n_posts`` vertical posts."""
    strips = [circle_m(radius_m, 0.0), circle_m(radius_m, altitude_m)]
    for k in range(n_posts):
        a = 2.0 * math.pi * k / n_posts
        x, y = radius_m * math.cos(a), radius_m * math.sin(a)
        strips.append(np.array([[x, y, 0.0], [x, y, altitude_m]]))
    return strips


def great_circle_arcs_m(start_m: FloatArray, end_m: FloatArray, R_m: float, n: int = 16) -> FloatArray:
    """(k, n, 3) arcs on the sphere of radius R from the directions of ``start_m`` to those of ``end_m`` (k, 3).

    The normalised chord points (``nlerp``) lie exactly on the great circle between the two directions (the
    defender's shortest path on the hemisphere); they are spaced unevenly in angle, which a drawing does not
    mind. Nearly antipodal pairs, where the chord passes the centre, use spherical interpolation.
    """
    u = start_m / np.maximum(np.linalg.norm(start_m, axis=1, keepdims=True), 1e-12)
    v = end_m / np.maximum(np.linalg.norm(end_m, axis=1, keepdims=True), 1e-12)
    s = np.linspace(0.0, 1.0, n)[None, :, None]  # (1, n, 1)
    pts = u[:, None, :] + s * (v - u)[:, None, :]
    norm = np.linalg.norm(pts, axis=2, keepdims=True)
    if norm.min() < 0.2:  # within ~23 deg of antipodal somewhere: slerp those rows
        bad = norm.min(axis=(1, 2)) < 0.2
        pts[bad] = _slerp(u[bad], v[bad], s)
        norm = np.linalg.norm(pts, axis=2, keepdims=True)
    out: FloatArray = (R_m / norm) * pts
    return out


def _slerp(u: FloatArray, v: FloatArray, s: FloatArray) -> FloatArray:
    """Spherical interpolation of unit vectors ``u`` -> ``v`` (k, 3) at fractions ``s`` (1, n, 1)."""
    omega = np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), np.sum(u * v, axis=1))[:, None, None]
    sin_omega = np.sin(omega)
    small = np.abs(sin_omega) < 1e-9
    if small.any():  # exactly antipodal: any great circle will do; go over the top (+z side)
        up = np.where(np.abs(u[:, 2:3]) < 0.9, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
        mid = up - np.sum(up * u, axis=1, keepdims=True) * u
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        half = np.minimum(s, 1.0 - s) * math.pi
        first = s <= 0.5
        w = np.where(first, u[:, None, :], v[:, None, :])
        alt = np.cos(half) * w + np.sin(half) * mid[:, None, :]
        regular = np.where(small, 1.0, sin_omega)
        reg = (np.sin((1.0 - s) * omega) * u[:, None, :] + np.sin(s * omega) * v[:, None, :]) / regular
        out: FloatArray = np.where(small, alt, reg)
        return out
    res: FloatArray = (
        np.sin((1.0 - s) * omega) * u[:, None, :] + np.sin(s * omega) * v[:, None, :]
    ) / sin_omega
    return res


def quat_mul_wxyz(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product of scalar-first quaternions, broadcast over leading axes."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def _left_matrix(q: FloatArray) -> FloatArray:
    """L(q) with ``q * p = L(q) p`` for scalar-first quaternions."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def _right_matrix(q: FloatArray) -> FloatArray:
    """R(q) with ``p * q = R(q) p`` for scalar-first quaternions."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


# q_G_FLU (xyzw) = P_xyzw * L(q_ENU_NED) * R(q_FRD_FLU) * q_NED_FRD (wxyz): one constant 4x4 matrix
_TO_XYZW = np.array([[0.0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0]])
_NED_FRD_TO_GAME_FLU = _TO_XYZW @ _left_matrix(_Q_ENU_FROM_NED_WXYZ) @ _right_matrix(_Q_FRD_FROM_FLU_WXYZ)


def ned_frd_to_game_flu_xyzw(q_ned_frd_wxyz: FloatArray) -> FloatArray:
    """(k, 4) body FRD -> local NED quaternions (wxyz) to body FLU -> game ENU quaternions (xyzw, Rerun's).

    ``q_G_FLU = q_ENU_NED * q_NED_FRD * q_FRD_FLU``. The small rotation between a vehicle's local NED and the
    game frame (earth curvature over tens of metres, micro-radians) is ignored. Rows that are not finite or
    have zero norm give the identity.
    """
    q = np.asarray(q_ned_frd_wxyz, dtype=float).reshape(-1, 4)
    norm = np.sqrt(np.einsum("ij,ij->i", q, q))[:, None]
    bad = ~(norm > 1e-9)  # also NaN
    out = (q / np.where(bad, 1.0, norm)) @ _NED_FRD_TO_GAME_FLU.T
    if bad.any():
        out = np.where(bad, np.array([0.0, 0.0, 0.0, 1.0]), out)
    return np.ascontiguousarray(out)


def yaw_to_xyzw(yaw_rad: FloatArray) -> FloatArray:
    """(k, 4) rotations about the game frame's z axis (yaw from +x toward +y) as xyzw quaternions."""
    h = 0.5 * np.asarray(yaw_rad, dtype=float).reshape(-1)
    z = np.zeros_like(h)
    return np.stack([z, z, np.sin(h), np.cos(h)], axis=1)


def rotate_by_xyzw(q_xyzw: FloatArray, v: FloatArray) -> FloatArray:
    """Rotate vectors ``v`` (k, 3) by quaternions ``q_xyzw`` (k, 4)."""
    q = np.asarray(q_xyzw, dtype=float).reshape(-1, 4)
    u, w = q[:, :3], q[:, 3:4]
    t = 2.0 * np.cross(u, v)
    out: FloatArray = v + w * t + np.cross(u, t)
    return out
