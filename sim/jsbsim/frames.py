"""Frames and units between JSBSim and the project (local NED about home, body FRD, SI).

JSBSim works in geodetic position, local-level NED, body FRD and ft / lbf / slug.

The JSBSim backend flies on a non-rotating sphere of radius ``PLANET_RADIUS_M`` (``aircraft/flat_planet.xml``)
with home at latitude 0, longitude 0, altitude 0. For a sphere the geodetic and geocentric latitudes agree,
and the home tangent-plane NED is, in ECEF (x through (0, 0), z through the north pole)::

    north = z,  east = y,  down = R - x,   with ECEF = (R + h) (cos lat cos lon, cos lat sin lon, sin lat)

which is exact (no flat-earth approximation). JSBSim's velocities and Euler angles are relative to the
local-level NED at the vehicle, which is tilted from the home NED by the angle ``distance / R``
(1.6e-5 rad at 100 m); :func:`jsbsim_to_native` rotates them into the home NED with the exact matrix ``C``.
"""

from __future__ import annotations

import math

import numpy as np

from sim.dynamics.jitcache import kernel
from sim.rotation import quat_from_rot, rot_from_euler
from sim.vehicle import FloatArray

M_PER_FT = 0.3048  # exact
N_PER_LBF = 4.4482216152605  # exact (avoirdupois pound-force)
NM_PER_LBFT = N_PER_LBF * M_PER_FT
KG_PER_SLUG = N_PER_LBF / M_PER_FT  # 1 slug = 1 lbf s^2 / ft = 14.5939 kg
KGM2_PER_SLUGFT2 = KG_PER_SLUG * M_PER_FT * M_PER_FT
PLANET_RADIUS_M = 6378137.0

# layout of the raw JSBSim read-out vector (float64[N_RAW]) filled by the backend
RAW_LAT = 0  # position/lat-geod-rad
RAW_LON = 1  # position/long-gc-rad
RAW_H = 2  # position/h-sl-ft
RAW_VN = 3  # velocities/v-north-fps (3: north, east, down)
RAW_PHI = 6  # attitude/phi-rad (3: phi, theta, psi)
RAW_P = 9  # velocities/p-rad_sec (3: p, q, r), body FRD
N_RAW = 12
RAW_PROPERTIES = (
    "position/lat-geod-rad",
    "position/long-gc-rad",
    "position/h-sl-ft",
    "velocities/v-north-fps",
    "velocities/v-east-fps",
    "velocities/v-down-fps",
    "attitude/phi-rad",
    "attitude/theta-rad",
    "attitude/psi-rad",
    "velocities/p-rad_sec",
    "velocities/q-rad_sec",
    "velocities/r-rad_sec",
)


def ned_to_geodetic(pos_ned_m: FloatArray) -> tuple[float, float, float]:
    """Home-NED position (m) -> (latitude rad, longitude rad, altitude above the sphere m)."""
    n, e, d = float(pos_ned_m[0]), float(pos_ned_m[1]), float(pos_ned_m[2])
    x = PLANET_RADIUS_M - d
    r = math.sqrt(x * x + e * e + n * n)
    return math.asin(n / r), math.atan2(e, x), r - PLANET_RADIUS_M


def geodetic_to_ned(lat_rad: float, lon_rad: float, h_m: float) -> FloatArray:
    """(latitude rad, longitude rad, altitude m) on the sphere -> home-NED position (m)."""
    r = PLANET_RADIUS_M + h_m
    cl = math.cos(lat_rad)
    return np.array(
        [r * math.sin(lat_rad), r * cl * math.sin(lon_rad), PLANET_RADIUS_M - r * cl * math.cos(lon_rad)]
    )


@kernel
def jsbsim_to_native(raw: FloatArray, x: FloatArray) -> None:
    """Fill ``x[0:13]`` (native layout: pos_ned_m, vel_ned_mps, quat_wxyz, omega_frd_radps) from ``raw``.

    ``raw``: JSBSim read-out (layout ``RAW_*``: geodetic position, local-level NED velocity in ft/s,
    Euler angles phi/theta/psi (ZYX) relative to the local-level NED, body rates rad/s).
    """
    lat = raw[0]
    lon = raw[1]
    r = PLANET_RADIUS_M + raw[2] * M_PER_FT
    sla = math.sin(lat)
    cla = math.cos(lat)
    slo = math.sin(lon)
    clo = math.cos(lon)
    x[0] = r * sla
    x[1] = r * cla * slo
    x[2] = PLANET_RADIUS_M - r * cla * clo
    # C: local-level NED at (lat, lon) -> home NED; columns are the local N, E, D axes in home NED
    c00 = cla
    c01 = 0.0
    c02 = -sla
    c10 = -sla * slo
    c11 = clo
    c12 = -cla * slo
    c20 = sla * clo
    c21 = slo
    c22 = cla * clo
    vn = raw[3] * M_PER_FT
    ve = raw[4] * M_PER_FT
    vd = raw[5] * M_PER_FT
    x[3] = c00 * vn + c01 * ve + c02 * vd
    x[4] = c10 * vn + c11 * ve + c12 * vd
    x[5] = c20 * vn + c21 * ve + c22 * vd
    # body -> local-level NED from ZYX Euler angles, then into home NED
    l00, l01, l02, l10, l11, l12, l20, l21, l22 = rot_from_euler(raw[6], raw[7], raw[8])
    m00 = c00 * l00 + c01 * l10 + c02 * l20
    m01 = c00 * l01 + c01 * l11 + c02 * l21
    m02 = c00 * l02 + c01 * l12 + c02 * l22
    m10 = c10 * l00 + c11 * l10 + c12 * l20
    m11 = c10 * l01 + c11 * l11 + c12 * l21
    m12 = c10 * l02 + c11 * l12 + c12 * l22
    m20 = c20 * l00 + c21 * l10 + c22 * l20
    m21 = c20 * l01 + c21 * l11 + c22 * l21
    m22 = c20 * l02 + c21 * l12 + c22 * l22
    # rotation matrix -> unit quaternion (Shepperd), scalar first, w >= 0, normalised
    x[6], x[7], x[8], x[9] = quat_from_rot(m00, m01, m02, m10, m11, m12, m20, m21, m22)
    x[10] = raw[9]
    x[11] = raw[10]
    x[12] = raw[11]
