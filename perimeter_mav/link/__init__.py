"""The MAVLink client side: endpoints, one VehicleLink per vehicle, autopilot profiles, lockstep, frames."""

from perimeter_mav.link.endpoint import Endpoint, EndpointError, parse_endpoint
from perimeter_mav.link.errors import (
    CommandRefusedError,
    CommandTimeoutError,
    HeartbeatTimeoutError,
    LinkError,
    LinkLostError,
    NoListenerError,
    SigningError,
)
from perimeter_mav.link.frames import GameFrameMap
from perimeter_mav.link.lockstep import LockstepDriver
from perimeter_mav.link.profiles import PROFILES, AutopilotProfile, profile_for
from perimeter_mav.link.vehicle_link import VehicleLink

__all__ = [
    "PROFILES",
    "AutopilotProfile",
    "CommandRefusedError",
    "CommandTimeoutError",
    "Endpoint",
    "EndpointError",
    "GameFrameMap",
    "HeartbeatTimeoutError",
    "LinkError",
    "LinkLostError",
    "LockstepDriver",
    "NoListenerError",
    "SigningError",
    "VehicleLink",
    "parse_endpoint",
    "profile_for",
]
