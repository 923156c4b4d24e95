"""WGS84 geodetic <-> ECEF <-> local NED / ENU conversions.

Shared by the simulated vehicle (``sim``) and the client side (``perimeter_mav.link`` / ``runner``): the only
module of ``perimeter_mav`` the simulator imports. Pure functions of values, no state, no I/O.

Conventions: latitude and longitude in degrees, altitude in metres above the WGS84 ellipsoid (the sim uses
the same number as "AMSL"; the geoid separation is not modelled). Local frames are tangent planes at an
origin: NED is x north, y east, z down; ENU is x east, y north, z up. Round trips are exact to well below a
millimetre over tens of kilometres (the conversions go through ECEF, no flat-earth approximation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

WGS84_A_M = 6378137.0
"""WGS84 semi-major axis, metres."""
WGS84_F = 1.0 / 298.257223563
"""WGS84 flattening."""
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
WGS84_EP2 = WGS84_E2 / (1.0 - WGS84_E2)


class GeoError(ValueError):
    """A geodetic value out of its domain (latitude beyond +-90 deg, non-finite numbers)."""


def _check_latlon(lat_deg: float, lon_deg: float) -> None:
    if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)) or abs(lat_deg) > 90.0:
        raise GeoError(f"invalid geodetic position lat={lat_deg!r} lon={lon_deg!r} (lat in [-90, 90])")


def geodetic_to_ecef(lat_deg: float, lon_deg: float, alt_m: float) -> FloatArray:
    """WGS84 geodetic position -> ECEF position in metres, shape (3,)."""
    _check_latlon(lat_deg, lon_deg)
    if not math.isfinite(alt_m):
        raise GeoError(f"invalid geodetic altitude alt={alt_m!r}")
    lat = math.radians(lat_deg)
    lon = math.radians(lon_deg)
    s_lat = math.sin(lat)
    c_lat = math.cos(lat)
    n_m = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s_lat * s_lat)
    return np.array(
        [
            (n_m + alt_m) * c_lat * math.cos(lon),
            (n_m + alt_m) * c_lat * math.sin(lon),
            (n_m * (1.0 - WGS84_E2) + alt_m) * s_lat,
        ]
    )


def ecef_to_geodetic(ecef_m: ArrayLike) -> tuple[float, float, float]:
    """ECEF position in metres -> ``(lat_deg, lon_deg, alt_m)`` on WGS84.

    Bowring's initial guess refined by Newton-style iterations on the latitude; converges to far below a
    millimetre for any point within a few hundred kilometres of the surface.
    """
    x, y, z = (float(v) for v in np.asarray(ecef_m, dtype=np.float64).reshape(3))
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise GeoError(f"non-finite ECEF position {(x, y, z)!r}")
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    if p < 1e-9:  # on the polar axis
        lat = math.copysign(math.pi / 2.0, z)
        return math.degrees(lat), math.degrees(lon), abs(z) - WGS84_B_M
    theta = math.atan2(z * WGS84_A_M, p * WGS84_B_M)
    lat = math.atan2(
        z + WGS84_EP2 * WGS84_B_M * math.sin(theta) ** 3,
        p - WGS84_E2 * WGS84_A_M * math.cos(theta) ** 3,
    )
    for _ in range(3):
        s_lat = math.sin(lat)
        n_m = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s_lat * s_lat)
        alt = p / math.cos(lat) - n_m if abs(lat) < math.radians(80.0) else z / s_lat - n_m * (1 - WGS84_E2)
        lat = math.atan2(z, p * (1.0 - WGS84_E2 * n_m / (n_m + alt)))
    s_lat = math.sin(lat)
    n_m = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s_lat * s_lat)
    alt = p / math.cos(lat) - n_m if abs(lat) < math.radians(80.0) else z / s_lat - n_m * (1.0 - WGS84_E2)
    return math.degrees(lat), math.degrees(lon), alt


def _rot_ecef_to_ned(lat_deg: float, lon_deg: float) -> FloatArray:
    lat = math.radians(lat_deg)
    lon = math.radians(lon_deg)
    sl, cl = math.sin(lat), math.cos(lat)
    so, co = math.sin(lon), math.cos(lon)
    return np.array(
        [
            [-sl * co, -sl * so, cl],
            [-so, co, 0.0],
            [-cl * co, -cl * so, -sl],
        ]
    )


@dataclass(frozen=True, slots=True)
class GeoOrigin:
    """A tangent-plane origin (e.g. a vehicle's home / EKF origin) with its rotation precomputed."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    ecef_m: FloatArray = field(init=False, repr=False, compare=False)  # (3,)
    rot_ecef_to_ned: FloatArray = field(init=False, repr=False, compare=False)  # (3, 3)

    def __post_init__(self) -> None:
        _check_latlon(self.lat_deg, self.lon_deg)
        object.__setattr__(self, "ecef_m", geodetic_to_ecef(self.lat_deg, self.lon_deg, self.alt_m))
        object.__setattr__(self, "rot_ecef_to_ned", _rot_ecef_to_ned(self.lat_deg, self.lon_deg))

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> FloatArray:
        """Geodetic position -> NED metres about this origin, shape (3,)."""
        return self.rot_ecef_to_ned @ (geodetic_to_ecef(lat_deg, lon_deg, alt_m) - self.ecef_m)

    def from_ned(self, pos_ned_m: ArrayLike) -> tuple[float, float, float]:
        """NED metres about this origin -> ``(lat_deg, lon_deg, alt_m)``."""
        ned = np.asarray(pos_ned_m, dtype=np.float64).reshape(3)
        return ecef_to_geodetic(self.ecef_m + self.rot_ecef_to_ned.T @ ned)

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> FloatArray:
        """Geodetic position -> ENU metres about this origin, shape (3,)."""
        return ned_to_enu(self.to_ned(lat_deg, lon_deg, alt_m))

    def from_enu(self, pos_enu_m: ArrayLike) -> tuple[float, float, float]:
        """ENU metres about this origin -> ``(lat_deg, lon_deg, alt_m)``."""
        return self.from_ned(enu_to_ned(pos_enu_m))


def ned_to_enu(vec_ned: ArrayLike) -> FloatArray:
    """Swap a NED vector (or an (N, 3) array of them) to ENU: (n, e, d) -> (e, n, -d)."""
    v = np.asarray(vec_ned, dtype=np.float64)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def enu_to_ned(vec_enu: ArrayLike) -> FloatArray:
    """Swap an ENU vector (or an (N, 3) array of them) to NED: (e, n, u) -> (n, e, -u)."""
    v = np.asarray(vec_enu, dtype=np.float64)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def geodetic_to_ned(
    lat_deg: float, lon_deg: float, alt_m: float, lat0_deg: float, lon0_deg: float, alt0_m: float
) -> FloatArray:
    """Geodetic position -> NED metres about the origin ``(lat0_deg, lon0_deg, alt0_m)``."""
    return GeoOrigin(lat0_deg, lon0_deg, alt0_m).to_ned(lat_deg, lon_deg, alt_m)


def ned_to_geodetic(
    pos_ned_m: ArrayLike, lat0_deg: float, lon0_deg: float, alt0_m: float
) -> tuple[float, float, float]:
    """NED metres about the origin ``(lat0_deg, lon0_deg, alt0_m)`` -> ``(lat_deg, lon_deg, alt_m)``."""
    return GeoOrigin(lat0_deg, lon0_deg, alt0_m).from_ned(pos_ned_m)


def geodetic_to_enu(
    lat_deg: float, lon_deg: float, alt_m: float, lat0_deg: float, lon0_deg: float, alt0_m: float
) -> FloatArray:
    """Geodetic position -> ENU metres about the origin ``(lat0_deg, lon0_deg, alt0_m)``."""
    return GeoOrigin(lat0_deg, lon0_deg, alt0_m).to_enu(lat_deg, lon_deg, alt_m)


def enu_to_geodetic(
    pos_enu_m: ArrayLike, lat0_deg: float, lon0_deg: float, alt0_m: float
) -> tuple[float, float, float]:
    """ENU metres about the origin ``(lat0_deg, lon0_deg, alt0_m)`` -> ``(lat_deg, lon_deg, alt_m)``."""
    return GeoOrigin(lat0_deg, lon0_deg, alt0_m).from_enu(pos_enu_m)
