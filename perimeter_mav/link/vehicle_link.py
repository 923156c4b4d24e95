"""A VehicleLink per vehicle: the client side of one MAVLink autopilot connection.

It waits for the autopilot's heartbeat (system and component discovered or given), learns the vehicle's
profile (ArduPilot, PX4; copter, rover) from it, requests the telemetry it needs, sets modes, arms, takes
off, streams position setpoints, keeps the latest typed state with the vehicle's own timestamp and its age,
and notices link loss. Every command waits for its COMMAND_ACK with retries; a refusal raises
:class:`CommandRefusedError` naming the command and the result.

The link is built in rooms, each a class on top of the one before (docs/architecture.md, "The link"):

- :class:`~perimeter_mav.link.channel.MavlinkChannel` (held, not inherited): transport, codec and signing,
  taps, deferred frames, datagrams decoded;
- :class:`~perimeter_mav.link.telemetry_state.TelemetryState`: which frames are the vehicle's (numbered and,
  in lockstep, de-duplicated) and what they say, one handler per message type;
- :class:`~perimeter_mav.link.connection.VehicleConnection`: the channel read into the state (``pump``,
  ``wait_until``), the handshake, the typed errors of a link that cannot work;
- :class:`~perimeter_mav.link.commands.CommandLink`: commands, parameters, telemetry rates, modes;
- :class:`~perimeter_mav.link.missions.MissionLink`: the mission protocol (the fence up, down, cleared);
- :class:`VehicleLink` (here): position setpoints, their lockstep stamps, and the lockstep advances.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.link.channel import LinkCounters
from perimeter_mav.link.errors import (
    CommandRefusedError,
    CommandTimeoutError,
    HeartbeatTimeoutError,
    LinkError,
    LinkLostError,
    NoListenerError,
    SigningError,
)
from perimeter_mav.link.missions import MissionLink
from perimeter_mav.link.telemetry_state import Heartbeat, LocalState, StatusText, SysStatus
from perimeter_mav.mavcodec import FrameEncoder
from perimeter_mav.mavwire import MAV_CMD_LOCKSTEP_ADVANCE
from perimeter_mav.mavwire import mavlink2 as M

FloatArray = NDArray[np.float64]
Message = Any  # pymavlink's MAVLink_message: the library is untyped, so its fields are Any

IGNORE_ACC = 0b111 << 6
IGNORE_VEL = 0b111 << 3
IGNORE_POS = 0b111
IGNORE_YAW = 1 << 10
IGNORE_YAW_RATE = 1 << 11
STAMP_MOD = 1 << 24  # setpoint stamps wrap here (exact in a float32 command parameter)

# The messages of every lockstep tick, framed without a message object (mavcodec.FrameEncoder)
_COMMAND_LONG = FrameEncoder(M.MAVLink_command_long_message)
_LOCAL_TARGET = FrameEncoder(M.MAVLink_set_position_target_local_ned_message)
_GLOBAL_TARGET = FrameEncoder(M.MAVLink_set_position_target_global_int_message)

__all__ = [
    "CommandRefusedError",
    "CommandTimeoutError",
    "Heartbeat",
    "HeartbeatTimeoutError",
    "LinkCounters",
    "LinkError",
    "LinkLostError",
    "LocalState",
    "NoListenerError",
    "SigningError",
    "StatusText",
    "SysStatus",
    "VehicleLink",
]


class VehicleLink(MissionLink):
    """Client side of one autopilot connection (see the module docstring); setpoints and lockstep here.

    Construct it as :class:`~perimeter_mav.link.connection.VehicleConnection` (the endpoint URL, ``name``,
    optional ``sysid`` / ``compid``, our ``source_system`` / ``source_component``, ``signing_key``,
    ``link_timeout_s``, ``clock``, ``sensor``); nothing is sent until :meth:`connect`.
    """

    #: lockstep: position targets wait for the next advance and go out in its datagram (set by the
    #: LockstepDriver; every other message is sent at once, behind them)
    defer_setpoints: bool = False
    #: ``time_boot_ms`` stamp of the newest position target sent (the lockstep advance carries it, so the
    #: vehicle refuses to move on without that target)
    setpoint_stamp_ms: int = 0
    #: the newest position target: its encoder and field values in wire order (sent again if a lockstep
    #: vehicle says it never arrived)
    _last_setpoint: tuple[FrameEncoder, tuple[Any, ...]] | None = None

    # ----------------------------------------------------------------- lockstep
    def advance(self, dt_s: float) -> None:
        """Lockstep (legacy form): ask a perimeter-sim vehicle to advance ``dt_s``; see ``advance_done``."""
        sysid, compid = self.target
        self.acks.pop(MAV_CMD_LOCKSTEP_ADVANCE, None)
        self.send(
            self.mav.command_long_encode(sysid, compid, MAV_CMD_LOCKSTEP_ADVANCE, 0, dt_s, 0, 0, 0, 0, 0, 0)
        )

    def advance_to(self, target_ms: int, *, attempt: int = 0) -> None:
        """Lockstep, exactly once: advance TO ``target_ms`` (a repeat is answered again, not stepped).

        Carries the stamp of the last position target sent, so the vehicle refuses to move on without it.
        """
        sysid, compid = self.target
        stamp = float(self.setpoint_stamp_ms % STAMP_MOD)
        params = (target_ms / 1000.0, float(target_ms), 1.0, stamp, 0.0, 0.0, 0.0)
        self.channel.send_encoded(
            _COMMAND_LONG, (*params, MAV_CMD_LOCKSTEP_ADVANCE, sysid, compid, attempt % 256)
        )

    def advance_done(self) -> bool:
        """True once the ACK of the last advance arrived (all of the interval's telemetry is in)."""
        return bool(self.acks.get(MAV_CMD_LOCKSTEP_ADVANCE))

    def resend_last_setpoint(self) -> None:
        """Send the last position target again (same stamp; re-encoded, so a signed link accepts it)."""
        if self._last_setpoint is not None:
            self.channel.send_encoded(*self._last_setpoint)

    # ----------------------------------------------------------------- setpoints
    def _next_stamp(self) -> int:
        """A ``time_boot_ms`` for the next target: ms since this link opened, strictly increasing."""
        wall = int((self.clock() - self.opened_s) * 1000) % STAMP_MOD
        self.setpoint_stamp_ms = max(wall, self.setpoint_stamp_ms + 1) % STAMP_MOD or 1
        return self.setpoint_stamp_ms

    def _send_target(self, enc: FrameEncoder, wire: tuple[Any, ...]) -> float:
        """A position target: remembered (sent again if a lockstep vehicle says it never arrived), then sent."""
        self._last_setpoint = (enc, wire)
        return self.channel.send_encoded(enc, wire, defer=self.defer_setpoints)

    def send_local_setpoint(
        self,
        pos_ned_m: FloatArray | None,
        vel_ned_mps: FloatArray | None = None,
        yaw_rad: float | None = None,
    ) -> float:
        """SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED; returns the send time (the link's clock)."""
        mask = IGNORE_ACC | IGNORE_YAW_RATE
        pos = np.zeros(3) if pos_ned_m is None else pos_ned_m
        vel = np.zeros(3) if vel_ned_mps is None else vel_ned_mps
        if pos_ned_m is None:
            mask |= IGNORE_POS
        if vel_ned_mps is None:
            mask |= IGNORE_VEL
        if yaw_rad is None:
            mask |= IGNORE_YAW
        sysid, compid = self.target
        wire = (
            self._next_stamp(),
            float(pos[0]),
            float(pos[1]),
            float(pos[2]),
            float(vel[0]),
            float(vel[1]),
            float(vel[2]),
            0.0,
            0.0,
            0.0,
            0.0 if yaw_rad is None else float(yaw_rad),
            0.0,
            mask,
            sysid,
            compid,
            M.MAV_FRAME_LOCAL_NED,
        )
        return self._send_target(_LOCAL_TARGET, wire)

    def send_global_setpoint(
        self, lat_deg: float, lon_deg: float, alt_m: float, vel_ned_mps: FloatArray | None = None
    ) -> float:
        """SET_POSITION_TARGET_GLOBAL_INT in MAV_FRAME_GLOBAL_INT (altitude AMSL)."""
        mask = IGNORE_ACC | IGNORE_YAW_RATE | IGNORE_YAW
        vel = np.zeros(3) if vel_ned_mps is None else vel_ned_mps
        if vel_ned_mps is None:
            mask |= IGNORE_VEL
        sysid, compid = self.target
        wire = (
            self._next_stamp(),
            round(lat_deg * 1e7),
            round(lon_deg * 1e7),
            float(alt_m),
            float(vel[0]),
            float(vel[1]),
            float(vel[2]),
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            mask,
            sysid,
            compid,
            M.MAV_FRAME_GLOBAL_INT,
        )
        return self._send_target(_GLOBAL_TARGET, wire)
