"""The game's fence as each autopilot gets it: an inclusion circle about the hemisphere's centre and a ceiling.

The runner checks every setpoint against the scenario's fence itself (:class:`~perimeter_mav.runner.actuation.
Fence`); :class:`AutopilotFence` is the same fence on the vehicle, so that it holds when the runner dies,
hangs or someone else commands the vehicle: one MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION of the scenario's fence
radius about the centre (the mission protocol, MAV_MISSION_TYPE_FENCE), the ceiling and the breach action
through the stack's own parameters (the profile's :meth:`~perimeter_mav.link.profiles.AutopilotProfile.
fence_params`). The speed parameters are capped for the game too (``SPEED_CAP_FACTOR`` times the player's
speed): a vehicle pushed out at 12 m/s overshoots PX4's fence by 20 m and more before its action takes
hold, at 1.6 m/s by a metre or two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.missions import MissionItem, fence_circle
from perimeter_mav.link.profiles import FenceAction

SPEED_CAP_FACTOR = 2.0  # the speed parameters are capped at this times the player's speed for every game
AVOID_DECEL_MPS2 = 1.0  # braking assumed when sizing the fence's margin (ArduPilot AC_Avoid's order)
FENCE_SAFETY_M = 1.0  # beyond the autopilot's own margin and the braking distance


@dataclass(frozen=True, slots=True)
class AutopilotFence:
    """An inclusion circle of ``radius_m`` about ``center``, a ceiling ``altitude_m`` above it, the action."""

    center: GeoOrigin
    radius_m: float
    altitude_m: float
    action: FenceAction

    def item(self) -> MissionItem:
        """The fence item uploaded."""
        return fence_circle(self.center.lat_deg, self.center.lon_deg, self.radius_m)

    def distance_m(self, lat_deg: float, lon_deg: float) -> float:
        """Horizontal distance of a point from the centre (m)."""
        ned = self.center.to_ned(lat_deg, lon_deg, self.center.alt_m)
        return math.hypot(float(ned[0]), float(ned[1]))

    def ceiling_above_m(self, alt_amsl_m: float) -> float:
        """The ceiling above a home at ``alt_amsl_m`` (what FENCE_ALT_MAX / GF_MAX_VER_DIST count from)."""
        return self.center.alt_m + self.altitude_m - alt_amsl_m


def braking_margin_m(speed_mps: float, autopilot_margin_m: float) -> float:
    """How far inside the fence a game must stay: the autopilot's margin, a stop from the capped speed, 1 m."""
    capped = SPEED_CAP_FACTOR * speed_mps
    return autopilot_margin_m + capped * capped / (2.0 * AVOID_DECEL_MPS2) + FENCE_SAFETY_M
