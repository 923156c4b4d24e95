"""The MAVLink client side: endpoints, one VehicleLink per vehicle, frame mapping to the game frame."""

from perimeter_mav.link.endpoint import Endpoint, EndpointError, parse_endpoint
from perimeter_mav.link.frames import GameFrameMap
from perimeter_mav.link.vehicle_link import (
    CommandRefusedError,
    CommandTimeoutError,
    HeartbeatTimeoutError,
    LinkError,
    LinkLostError,
    VehicleLink,
)

__all__ = [
    "CommandRefusedError",
    "CommandTimeoutError",
    "Endpoint",
    "EndpointError",
    "GameFrameMap",
    "HeartbeatTimeoutError",
    "LinkError",
    "LinkLostError",
    "VehicleLink",
    "parse_endpoint",
]
