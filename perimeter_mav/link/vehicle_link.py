"""A VehicleLink per vehicle: the client side of one MAVLink autopilot connection.

It waits for the autopilot's heartbeat (system and component discovered or given), detects the flavour
(ArduPilot, PX4) and vehicle type from it, requests the telemetry it needs, sets modes, arms, takes off,
streams position setpoints, keeps the latest typed state with the vehicle's own timestamp and its age, and
notices link loss. Every command waits for its COMMAND_ACK with retries; a refusal raises
:class:`CommandRefusedError` naming the command and the result.

One link, one socket, no threads: :meth:`pump` reads whatever is ready; the blocking helpers wait on the
socket with ``selectors`` and a deadline.
"""

from __future__ import annotations

import collections
import math
import selectors
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.endpoint import Endpoint, Transport, open_transport, parse_endpoint
from perimeter_mav.mavwire import (
    ARDUCOPTER_MODES,
    ARDUROVER_MODES,
    MAV_CMD_LOCKSTEP_ADVANCE,
    SIGNING_EPOCH_UNIX_S,
    mavlink2,
    px4_custom_mode,
    px4_mode_name,
    signing_key_from_text,
)

FloatArray = NDArray[np.float64]
Flavour = Literal["ardupilot", "px4", "unknown"]

M = mavlink2
IGNORE_ACC = 0b111 << 6
IGNORE_VEL = 0b111 << 3
IGNORE_POS = 0b111
IGNORE_YAW = 1 << 10
IGNORE_YAW_RATE = 1 << 11


# ArduPilot's stream groups (REQUEST_DATA_STREAM) for the messages a game needs
_DATA_STREAM_OF = {
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: M.MAV_DATA_STREAM_POSITION,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: M.MAV_DATA_STREAM_POSITION,
    M.MAVLINK_MSG_ID_ATTITUDE: M.MAV_DATA_STREAM_EXTRA1,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: M.MAV_DATA_STREAM_EXTRA1,
}


class LinkError(RuntimeError):
    """Base of the link's typed errors; names the vehicle."""


class HeartbeatTimeoutError(LinkError):
    """No autopilot heartbeat arrived in time."""


class LinkLostError(LinkError):
    """The vehicle stopped answering."""


class CommandTimeoutError(LinkError):
    """A command got no COMMAND_ACK after all retries."""


class CommandRefusedError(LinkError):
    """A command was acknowledged with a result other than ACCEPTED."""

    def __init__(self, vehicle: str, command: str, result: str) -> None:
        self.vehicle, self.command, self.result = vehicle, command, result
        super().__init__(f"{vehicle}: {command} refused with {result}")


def _enum_name(enum: str, value: int) -> str:
    entry = M.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum}({value})"


@dataclass(frozen=True, slots=True)
class LocalState:
    """Latest LOCAL_POSITION_NED, with the vehicle's timestamp and when it arrived here."""

    t_vehicle_s: float  # time_boot_ms / 1000 of the vehicle
    pos_ned_m: FloatArray  # (3,)
    vel_ned_mps: FloatArray  # (3,)
    rx_mono_s: float  # time.monotonic() at arrival
    seq: int  # how many LOCAL_POSITION_NED have arrived so far


@dataclass(slots=True)
class Heartbeat:
    """What the autopilot's heartbeat says."""

    sysid: int
    compid: int
    autopilot: int
    mav_type: int
    base_mode: int
    custom_mode: int
    system_status: int

    @property
    def armed(self) -> bool:
        """The armed bit."""
        return bool(self.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


@dataclass(slots=True)
class LinkCounters:
    """Traffic statistics."""

    rx_messages: int = 0
    rx_bad: int = 0
    tx_messages: int = 0
    statustext: list[str] = field(default_factory=list)


class VehicleLink:
    """Client side of one autopilot connection (see the module docstring)."""

    def __init__(
        self,
        endpoint: str | Endpoint,
        *,
        name: str,
        sysid: int | None = None,
        compid: int | None = None,
        source_system: int = 255,
        source_component: int = M.MAV_COMP_ID_MISSIONPLANNER,
        signing_key: str | None = None,
        link_timeout_s: float = 2.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.name = name
        self.endpoint = parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
        self.transport: Transport = open_transport(self.endpoint)
        self.mav = M.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self.mav.robust_parsing = True
        if signing_key:
            self.mav.signing.secret_key = signing_key_from_text(signing_key)
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 1
            self.mav.signing.timestamp = int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)
        self.want_sysid, self.want_compid = sysid, compid
        self.link_timeout_s = link_timeout_s
        self.clock = clock
        self.heartbeat: Heartbeat | None = None
        self.local: LocalState | None = None
        self.attitude_q: FloatArray | None = None
        self.global_pos: tuple[float, float, float] | None = None  # lat, lon, alt AMSL
        self.home: tuple[float, float, float, FloatArray] | None = None  # lat, lon, alt, local xyz of home
        self.origin_geo: tuple[float, float, float] | None = None  # GPS_GLOBAL_ORIGIN
        self.acks: dict[int, list[object]] = {}
        self.params: dict[str, float] = {}
        self.last_rx_s = clock()
        self.counters = LinkCounters()
        self.on_message: Callable[[object], None] | None = None
        self._t0 = clock()
        self._local_seq = 0
        self._pending: collections.deque[bytes] = collections.deque()
        self._sel = selectors.DefaultSelector()
        self._sel.register(self.transport.fileno(), selectors.EVENT_READ)

    # ----------------------------------------------------------------- plumbing
    def close(self) -> None:
        """Close the transport."""
        self._sel.close()
        self.transport.close()

    def fileno(self) -> int:
        """Descriptor for an outer selectors loop."""
        return self.transport.fileno()

    @property
    def target(self) -> tuple[int, int]:
        """The autopilot's (sysid, compid); broadcast (0, 0) until its heartbeat is known."""
        if self.heartbeat is None:
            return (self.want_sysid or 0, self.want_compid or 0)
        return self.heartbeat.sysid, self.heartbeat.compid

    def send(self, msg: object) -> float:
        """Encode and send one message; returns time.monotonic() after it left the socket."""
        self.transport.send(msg.pack(self.mav))  # type: ignore[attr-defined]
        self.counters.tx_messages += 1
        return self.clock()

    def pump(self, *, until_position: bool = False) -> int:
        """Read and decode everything that is ready; returns the number of messages handled.

        With ``until_position`` it stops right after a datagram that carried a LOCAL_POSITION_NED and keeps
        the rest for the next call, so that a decision waiting for that state is not delayed by decoding
        the telemetry queued behind it.
        """
        n = 0
        self._pending.extend(self.transport.recv_all())
        while self._pending:
            chunk = self._pending.popleft()
            seq_before = self._local_seq
            try:
                msgs = self.mav.parse_buffer(chunk) or []
            except Exception:  # a malformed frame: counted and dropped, the parser is reset
                self.counters.rx_bad += 1
                self.mav.buf = bytearray()
                self.mav.buf_index = 0
                continue
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    self.counters.rx_bad += 1
                    continue
                n += 1
                self._handle(msg)
            if until_position and self._local_seq != seq_before:
                break
        return n

    @property
    def has_pending(self) -> bool:
        """Received datagrams not decoded yet (left by ``pump(until_position=True)``)."""
        return bool(self._pending)

    def wait(self, timeout_s: float) -> None:
        """Block until data is ready or the timeout passes, then pump."""
        if timeout_s > 0 and not self._pending:
            self._sel.select(timeout_s)
        self.pump()

    def wait_until(self, predicate: Callable[[], object], timeout_s: float, what: str) -> object:
        """Pump until ``predicate()`` is truthy; raises LinkLostError naming ``what`` on timeout."""
        deadline = self.clock() + timeout_s
        while True:
            self.pump()
            value = predicate()
            if value:
                return value
            left = deadline - self.clock()
            if left <= 0:
                raise LinkLostError(f"{self.name}: no {what} within {timeout_s:.1f} s from {self.endpoint}")
            self._sel.select(min(left, 0.05))

    def _handle(self, msg: object) -> None:
        mtype = msg.get_type()  # type: ignore[attr-defined]
        src = msg.get_srcSystem(), msg.get_srcComponent()  # type: ignore[attr-defined]
        if mtype == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS or msg.autopilot == M.MAV_AUTOPILOT_INVALID:  # type: ignore[attr-defined]
                return
            if self.want_sysid is not None and src[0] != self.want_sysid:
                return
            if self.want_compid is not None and src[1] != self.want_compid:
                return
            if self.heartbeat is not None and src != (self.heartbeat.sysid, self.heartbeat.compid):
                return
            self.heartbeat = Heartbeat(
                src[0],
                src[1],
                msg.autopilot,
                msg.type,
                msg.base_mode,
                msg.custom_mode,  # type: ignore[attr-defined]
                msg.system_status,
            )  # type: ignore[attr-defined]
        if self.heartbeat is not None and src[0] != self.heartbeat.sysid:
            return
        self.counters.rx_messages += 1
        self.last_rx_s = self.clock()
        if mtype == "LOCAL_POSITION_NED":
            self._local_seq += 1
            self.local = LocalState(
                msg.time_boot_ms / 1000.0,  # type: ignore[attr-defined]
                np.array([msg.x, msg.y, msg.z], dtype=float),  # type: ignore[attr-defined]
                np.array([msg.vx, msg.vy, msg.vz], dtype=float),  # type: ignore[attr-defined]
                self.last_rx_s,
                self._local_seq,
            )
        elif mtype == "COMMAND_ACK":
            self.acks.setdefault(msg.command, []).append(msg)  # type: ignore[attr-defined]
        elif mtype == "ATTITUDE_QUATERNION":
            self.attitude_q = np.array([msg.q1, msg.q2, msg.q3, msg.q4], dtype=float)  # type: ignore[attr-defined]
        elif mtype == "GLOBAL_POSITION_INT":
            self.global_pos = (msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0)  # type: ignore[attr-defined]
        elif mtype == "HOME_POSITION":
            self.home = (
                msg.latitude / 1e7,
                msg.longitude / 1e7,
                msg.altitude / 1000.0,  # type: ignore[attr-defined]
                np.array([msg.x, msg.y, msg.z], dtype=float),
            )  # type: ignore[attr-defined]
        elif mtype == "GPS_GLOBAL_ORIGIN":
            self.origin_geo = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)  # type: ignore[attr-defined]
        elif mtype == "PARAM_VALUE":
            self.params[msg.param_id] = float(msg.param_value)  # type: ignore[attr-defined]
        elif mtype == "STATUSTEXT":
            self.counters.statustext.append(msg.text)  # type: ignore[attr-defined]
            del self.counters.statustext[:-50]
        if self.on_message is not None:
            self.on_message(msg)

    # ----------------------------------------------------------------- state
    @property
    def flavour(self) -> Flavour:
        """Autopilot flavour from the heartbeat."""
        if self.heartbeat is None:
            return "unknown"
        if self.heartbeat.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA:
            return "ardupilot"
        if self.heartbeat.autopilot == M.MAV_AUTOPILOT_PX4:
            return "px4"
        return "unknown"

    @property
    def is_rover(self) -> bool:
        """True for ground vehicles (MAV_TYPE_GROUND_ROVER / SURFACE_BOAT)."""
        return self.heartbeat is not None and self.heartbeat.mav_type in (
            M.MAV_TYPE_GROUND_ROVER,
            M.MAV_TYPE_SURFACE_BOAT,
        )

    @property
    def mode_name(self) -> str:
        """The current mode, by name."""
        if self.heartbeat is None:
            return "?"
        cm = self.heartbeat.custom_mode
        if self.flavour == "px4":
            return px4_mode_name(cm)
        table = ARDUROVER_MODES if self.is_rover else ARDUCOPTER_MODES
        return next((k for k, v in table.items() if v == cm), f"?{cm}")

    def age_s(self) -> float:
        """Seconds since the last message from the vehicle."""
        return self.clock() - self.last_rx_s

    def check_alive(self) -> None:
        """Raise LinkLostError if the vehicle has been silent longer than ``link_timeout_s``."""
        if self.age_s() > self.link_timeout_s:
            raise LinkLostError(
                f"{self.name}: vehicle silent for {self.age_s():.1f} s (link lost) on {self.endpoint}"
            )

    def geo_origin(self) -> GeoOrigin:
        """Geodetic origin of the vehicle's local NED frame: GPS_GLOBAL_ORIGIN, else from HOME_POSITION."""
        if self.origin_geo is not None:
            return GeoOrigin(*self.origin_geo)
        if self.home is not None:
            lat, lon, alt, local = self.home
            return GeoOrigin(*GeoOrigin(lat, lon, alt).from_ned(-local))
        raise LinkError(f"{self.name}: the vehicle has not reported GPS_GLOBAL_ORIGIN or HOME_POSITION")

    # ----------------------------------------------------------------- handshake
    def connect(self, timeout_s: float = 10.0, *, pump: Callable[[], None] | None = None) -> Heartbeat:
        """Say hello (so a udpout peer learns us), then wait for the autopilot's heartbeat.

        ``pump`` is called while waiting (a lockstep driver advances the vehicle's time there).
        """
        deadline = self.clock() + timeout_s

        def seen() -> Heartbeat | None:
            if pump is not None and self.heartbeat is None:
                pump()
            return self.heartbeat

        while self.heartbeat is None:
            self.send_gcs_heartbeat()
            try:
                self.wait_until(seen, min(1.0, max(deadline - self.clock(), 0.01)), "heartbeat")
            except LinkLostError:
                if self.clock() >= deadline:
                    raise HeartbeatTimeoutError(
                        f"{self.name}: no autopilot heartbeat within {timeout_s:.1f} s on {self.endpoint}"
                    ) from None
        return self.heartbeat

    def send_gcs_heartbeat(self) -> None:
        """Our own 1 Hz heartbeat (autopilots' GCS failsafes count it)."""
        self.send(
            self.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
        )

    # ----------------------------------------------------------------- commands
    def command_long(
        self,
        command: int,
        params: tuple[float, ...] = (),
        *,
        timeout_s: float = 0.5,
        retries: int = 3,
        pump: Callable[[], None] | None = None,
    ) -> object:
        """Send COMMAND_LONG and wait for its ACK (retrying with the confirmation counter).

        ``pump`` (optional) is called while waiting, e.g. to keep a lockstep simulation advancing.
        """
        p = (list(params) + [0.0] * 7)[:7]
        name = _enum_name("MAV_CMD", command)
        sysid, compid = self.target
        for attempt in range(retries + 1):
            self.acks.pop(command, None)
            self.send(self.mav.command_long_encode(sysid, compid, command, attempt, *p))
            deadline = self.clock() + timeout_s
            while self.clock() < deadline:
                if pump is not None:
                    pump()
                self.wait(min(0.02, max(deadline - self.clock(), 0.0)))
                for ack in self.acks.pop(command, []):
                    result = ack.result  # type: ignore[attr-defined]
                    if result == M.MAV_RESULT_IN_PROGRESS:
                        deadline = self.clock() + timeout_s
                        continue
                    if result != M.MAV_RESULT_ACCEPTED:
                        raise CommandRefusedError(self.name, name, _enum_name("MAV_RESULT", result))
                    return ack
        if self.age_s() > min(self.link_timeout_s, (retries + 1) * timeout_s):
            raise LinkLostError(
                f"{self.name}: vehicle silent for {self.age_s():.1f} s (link lost) on {self.endpoint}; "
                f"no COMMAND_ACK for {name}"
            )
        raise CommandTimeoutError(f"{self.name}: no COMMAND_ACK for {name} after {retries + 1} attempts")

    def set_param(
        self,
        name: str,
        value: float,
        *,
        timeout_s: float = 1.0,
        retries: int = 3,
        pump: Callable[[], None] | None = None,
    ) -> float:
        """PARAM_SET and wait for the PARAM_VALUE echo; returns the value the autopilot kept."""
        sysid, compid = self.target
        for _ in range(retries + 1):
            self.params.pop(name, None)
            self.send(
                self.mav.param_set_encode(sysid, compid, name.encode(), float(value), M.MAV_PARAM_TYPE_REAL32)
            )
            deadline = self.clock() + timeout_s
            while self.clock() < deadline:
                if pump is not None:
                    pump()
                self.wait(0.01)
                if name in self.params:
                    return self.params[name]
        raise CommandTimeoutError(f"{self.name}: no PARAM_VALUE echo for PARAM_SET {name} = {value}")

    def get_param(
        self, name: str, *, timeout_s: float = 1.0, pump: Callable[[], None] | None = None
    ) -> float:
        """PARAM_REQUEST_READ by name."""
        sysid, compid = self.target
        self.params.pop(name, None)
        self.send(self.mav.param_request_read_encode(sysid, compid, name.encode(), -1))
        deadline = self.clock() + timeout_s
        while self.clock() < deadline:
            if pump is not None:
                pump()
            self.wait(0.01)
            if name in self.params:
                return self.params[name]
        raise CommandTimeoutError(f"{self.name}: no PARAM_VALUE for {name}")

    def request_interval(
        self,
        message_id: int,
        rate_hz: float,
        *,
        required: bool = True,
        pump: Callable[[], None] | None = None,
    ) -> None:
        """SET_MESSAGE_INTERVAL for one message (``rate_hz <= 0`` stops it).

        Refused or unanswered: an optional request (``required=False``, a rate that is merely nicer to have)
        is dropped; a required one falls back on ArduPilot to REQUEST_DATA_STREAM for the stream group that
        carries the message (position, attitude), and otherwise raises.
        """
        interval_us = -1 if rate_hz <= 0 else int(1e6 / rate_hz)
        try:
            self.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, (message_id, interval_us), pump=pump)
        except (CommandRefusedError, CommandTimeoutError):
            if not required:
                return
            stream = _DATA_STREAM_OF.get(message_id)
            if self.flavour != "ardupilot" or stream is None:
                raise
            sysid, compid = self.target
            self.send(self.mav.request_data_stream_encode(sysid, compid, stream, round(rate_hz), 1))

    def request_message(self, message_id: int, *, pump: Callable[[], None] | None = None) -> None:
        """MAV_CMD_REQUEST_MESSAGE (the answer arrives as telemetry)."""
        self.command_long(M.MAV_CMD_REQUEST_MESSAGE, (message_id,), pump=pump)

    def set_mode(self, name: str, *, timeout_s: float = 3.0, pump: Callable[[], None] | None = None) -> None:
        """Set a mode by name (``GUIDED``, ``BRAKE``, ``HOLD``; PX4 ``OFFBOARD``, ``AUTO.LOITER``...)."""
        if self.flavour == "px4":
            main, sub = px4_custom_mode(name)
            params: tuple[float, ...] = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)
            want = (main << 16) | (sub << 24)
        else:
            table = ARDUROVER_MODES if self.is_rover else ARDUCOPTER_MODES
            if name not in table:
                raise LinkError(f"{self.name}: mode {name!r} unknown; accepted: {', '.join(table)}")
            want = table[name]
            params = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, want)
        self.command_long(M.MAV_CMD_DO_SET_MODE, params, pump=pump)
        mask = 0xFFFF0000 if self.flavour == "px4" else 0xFFFFFFFF

        def in_mode() -> bool:
            if pump is not None:
                pump()
            return self.heartbeat is not None and (self.heartbeat.custom_mode & mask) == (want & mask)

        self.wait_until(in_mode, timeout_s, f"heartbeat in mode {name}")

    def arm(
        self, *, force: bool = False, pump: Callable[[], None] | None = None, timeout_s: float = 3.0
    ) -> None:
        """Arm (waits for the armed bit)."""
        self.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, (1, 21196 if force else 0), pump=pump)

        def armed() -> bool:
            if pump is not None:
                pump()
            return self.heartbeat is not None and self.heartbeat.armed

        self.wait_until(armed, timeout_s, "armed heartbeat")

    def disarm(self, *, force: bool = False) -> None:
        """Disarm."""
        self.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196 if force else 0))

    def takeoff(self, alt_m: float, *, pump: Callable[[], None] | None = None) -> None:
        """MAV_CMD_NAV_TAKEOFF to ``alt_m`` above home (ArduPilot semantics of param 7)."""
        self.command_long(M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, alt_m), pump=pump)

    def advance(self, dt_s: float) -> None:
        """Lockstep: ask a perimeter-sim vehicle to advance ``dt_s`` (non-blocking, see ``advance_done``)."""
        sysid, compid = self.target
        self.acks.pop(MAV_CMD_LOCKSTEP_ADVANCE, None)
        self.send(
            self.mav.command_long_encode(sysid, compid, MAV_CMD_LOCKSTEP_ADVANCE, 0, dt_s, 0, 0, 0, 0, 0, 0)
        )

    def advance_done(self) -> bool:
        """True once the ACK of the last advance arrived (all of the interval's telemetry is in)."""
        return bool(self.acks.get(MAV_CMD_LOCKSTEP_ADVANCE))

    # ----------------------------------------------------------------- setpoints
    def send_local_setpoint(
        self,
        pos_ned_m: FloatArray | None,
        vel_ned_mps: FloatArray | None = None,
        yaw_rad: float | None = None,
    ) -> float:
        """SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED; returns the send time (monotonic)."""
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
        msg = self.mav.set_position_target_local_ned_encode(
            int((self.clock() - self._t0) * 1000) & 0xFFFFFFFF,
            sysid,
            compid,
            M.MAV_FRAME_LOCAL_NED,
            mask,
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
        )
        return self.send(msg)

    def send_global_setpoint(
        self, lat_deg: float, lon_deg: float, alt_m: float, vel_ned_mps: FloatArray | None = None
    ) -> float:
        """SET_POSITION_TARGET_GLOBAL_INT in MAV_FRAME_GLOBAL_INT (altitude AMSL)."""
        mask = IGNORE_ACC | IGNORE_YAW_RATE | IGNORE_YAW
        vel = np.zeros(3) if vel_ned_mps is None else vel_ned_mps
        if vel_ned_mps is None:
            mask |= IGNORE_VEL
        sysid, compid = self.target
        msg = self.mav.set_position_target_global_int_encode(
            int((self.clock() - self._t0) * 1000) & 0xFFFFFFFF,
            sysid,
            compid,
            M.MAV_FRAME_GLOBAL_INT,
            mask,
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
        )
        return self.send(msg)
