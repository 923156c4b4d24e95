"""Mapping each vehicle's local NED frame into the game frame G and back.

Two real vehicles do not share a local origin. Each vehicle's NED frame is tied to the geodetic position of
its own origin (GPS_GLOBAL_ORIGIN / HOME_POSITION); the game frame G is ENU about the hemisphere's centre
(:mod:`perimeter_mav.game.frames`). Both maps go through ECEF and are affine, so the composition
``p_G = A p_NED + b`` is exact (no flat-earth approximation) and costs one 3x3 product per conversion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.geo import GeoOrigin

FloatArray = NDArray[np.float64]


def origin_of_local_frame(lat_deg: float, lon_deg: float, alt_m: float, pos_ned_m: FloatArray) -> GeoOrigin:
    """The geodetic origin of a local NED frame in which the point ``(lat, lon, alt)`` sits at ``pos_ned_m``.

    HOME_POSITION gives home both ways (geodetic and local), GLOBAL_POSITION_INT and LOCAL_POSITION_NED of
    the same instant give the vehicle both ways: either pins the frame's origin.
    """
    return GeoOrigin(*GeoOrigin(lat_deg, lon_deg, alt_m).from_ned(-np.asarray(pos_ned_m, dtype=np.float64)))


_NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True, slots=True)
class GameFrameMap:
    """Affine map between one vehicle's local NED frame and the game frame G."""

    center: GeoOrigin
    vehicle_origin: GeoOrigin
    A: FloatArray = field(init=False, repr=False)  # (3, 3) NED -> G rotation
    b: FloatArray = field(init=False, repr=False)  # (3,) the vehicle origin in G

    def __post_init__(self) -> None:
        rot = _NED_TO_ENU @ self.center.rot_ecef_to_ned @ self.vehicle_origin.rot_ecef_to_ned.T
        off = _NED_TO_ENU @ self.center.rot_ecef_to_ned @ (self.vehicle_origin.ecef_m - self.center.ecef_m)
        object.__setattr__(self, "A", rot)
        object.__setattr__(self, "b", off)

    def ned_to_game(self, pos_ned_m: FloatArray) -> FloatArray:
        """Vehicle-local NED position -> game frame position."""
        out: FloatArray = self.A @ pos_ned_m + self.b
        return out

    def ned_vel_to_game(self, vel_ned_mps: FloatArray) -> FloatArray:
        """Vehicle-local NED velocity -> game frame velocity."""
        out: FloatArray = self.A @ vel_ned_mps
        return out

    def game_to_ned(self, pos_g_m: FloatArray) -> FloatArray:
        """Game frame position -> vehicle-local NED position."""
        out: FloatArray = self.A.T @ (pos_g_m - self.b)
        return out

    def game_vel_to_ned(self, vel_g_mps: FloatArray) -> FloatArray:
        """Game frame velocity -> vehicle-local NED velocity."""
        out: FloatArray = self.A.T @ vel_g_mps
        return out

    def game_to_geodetic(self, pos_g_m: FloatArray) -> tuple[float, float, float]:
        """Game frame position -> (lat_deg, lon_deg, alt_m AMSL)."""
        return self.center.from_enu(pos_g_m)
