"""A VehicleLink per vehicle: the client side of one MAVLink autopilot connection.

It waits for the autopilot's heartbeat (system and component discovered or given), detects the flavour
(ArduPilot, PX4) and vehicle type from it, requests the telemetry it needs, sets modes, arms, takes off,
streams position setpoints, keeps the latest typed state with the vehicle's own timestamp and its age, and
notices link loss. Every command waits for its COMMAND_ACK with retries; a refusal raises
:class:`CommandRefusedError` naming the command and the result.

One link, one socket, no threads: :meth:`pump` reads whatever is ready; the blocking helpers wait on the
socket with ``selectors`` and a deadline.

What the link keeps of the vehicle: the newest LOCAL_POSITION_NED by the vehicle's own time (an older one
arriving late never replaces a newer one), the heartbeat (mode, armed bit), SYS_STATUS (pre-arm health),
EXTENDED_SYS_STATE (landed state), every STATUSTEXT with its severity (handed to ``on_statustext``), the
origin, and an estimate of the vehicle's clock from TIMESYNC (:mod:`perimeter_mav.link.clocksync`).
It also notices what makes a link fail silently: the vehicle signing its messages while we have no key,
signatures that do not match our key, and a UDP port nobody listens on.
"""

from __future__ import annotations

import collections
import contextlib
import math
import selectors
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.clocksync import ClockSync
from perimeter_mav.link.endpoint import Endpoint, Transport, open_transport, parse_endpoint
from perimeter_mav.link.errors import (
    CommandRefusedError,
    CommandTimeoutError,
    HeartbeatTimeoutError,
    LinkError,
    LinkLostError,
    NoListenerError,
    SigningError,
)
from perimeter_mav.link.frames import origin_of_local_frame
from perimeter_mav.mavcodec import FastMAVLink, FrameEncoder
from perimeter_mav.mavcodec import pack as pack_frame
from perimeter_mav.mavwire import (
    ARDUCOPTER_MODES,
    ARDUROVER_MODES,
    MAV_CMD_LOCKSTEP_ADVANCE,
    MAV_CMD_LOCKSTEP_RESET,
    SIGNING_EPOCH_UNIX_S,
    mavlink2,
    mode_name,
    px4_custom_mode,
    signing_key_from_text,
)

FloatArray = NDArray[np.float64]
Flavour = Literal["ardupilot", "px4", "unknown"]
_T = TypeVar("_T")
Message = Any  # pymavlink's MAVLink_message: the library is untyped, so its fields are Any

M = mavlink2
IGNORE_ACC = 0b111 << 6
IGNORE_VEL = 0b111 << 3
IGNORE_POS = 0b111
IGNORE_YAW = 1 << 10
IGNORE_YAW_RATE = 1 << 11

# The messages of every lockstep tick, framed without a message object (mavcodec.FrameEncoder)
_COMMAND_LONG = FrameEncoder(M.MAVLink_command_long_message)
_LOCAL_TARGET = FrameEncoder(M.MAVLink_set_position_target_local_ned_message)
_GLOBAL_TARGET = FrameEncoder(M.MAVLink_set_position_target_global_int_message)


# ArduPilot's stream groups (REQUEST_DATA_STREAM) for the messages a game needs
_DATA_STREAM_OF = {
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: M.MAV_DATA_STREAM_POSITION,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: M.MAV_DATA_STREAM_POSITION,
    M.MAVLINK_MSG_ID_ATTITUDE: M.MAV_DATA_STREAM_EXTRA1,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: M.MAV_DATA_STREAM_EXTRA1,
}


__all__ = [
    "CommandRefusedError",
    "CommandTimeoutError",
    "Heartbeat",
    "HeartbeatTimeoutError",
    "LinkError",
    "LinkLostError",
    "LocalState",
    "NoListenerError",
    "SigningError",
    "StatusText",
    "SysStatus",
    "VehicleLink",
]

SEQ_WINDOW = 64  # frames whose sequence numbers count as "seen" for lockstep de-duplication
STAMP_MOD = 1 << 24  # setpoint stamps wrap here (exact in a float32 command parameter)
MAX_DATAGRAM_BYTES = 1400  # deferred frames share a datagram with the next message up to this size
REBOOT_BACKSTEP_S = 10.0  # a position this much older than the newest means the vehicle rebooted
REASON_WAIT_S = 0.5  # after a refusal, how long to wait for the STATUSTEXT that says why
REFUSED_LIMIT = 3  # "port unreachable" answers before a UDP endpoint is declared without listener
SEVERITY_NAMES = ("emergency", "alert", "critical", "error", "warning", "notice", "info", "debug")


MAX_ABS_VALUE = 1e6  # m, m/s: beyond this a received position or velocity is nonsense


def _valid_geo(lat_deg: float, lon_deg: float, alt_m: float) -> bool:
    """A usable geodetic origin: finite, on the globe, not the 0/0 'not set' placeholder."""
    return (
        all(math.isfinite(v) for v in (lat_deg, lon_deg, alt_m))
        and abs(lat_deg) <= 90.0
        and abs(lon_deg) <= 180.0
        and abs(alt_m) < 1e5
        and (lat_deg, lon_deg) != (0.0, 0.0)
    )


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


@dataclass(frozen=True, slots=True)
class StatusText:
    """One STATUSTEXT of the vehicle: MAV_SEVERITY (0 emergency .. 7 debug), text, arrival time here."""

    severity: int
    text: str
    rx_mono_s: float

    @property
    def level(self) -> str:
        """The severity's name (``"warning"``, ``"info"``, ...)."""
        return SEVERITY_NAMES[self.severity] if 0 <= self.severity < len(SEVERITY_NAMES) else "info"


@dataclass(frozen=True, slots=True)
class SysStatus:
    """SYS_STATUS sensor bitmasks (MAV_SYS_STATUS_SENSOR)."""

    present: int
    enabled: int
    health: int

    @property
    def prearm_ok(self) -> bool | None:
        """The autopilot's own pre-arm verdict (None if it does not report it)."""
        bit = M.MAV_SYS_STATUS_PREARM_CHECK
        if not self.present & bit:
            return None
        return bool(self.health & bit)


@dataclass(slots=True)
class LinkCounters:
    """Traffic statistics."""

    rx_messages: int = 0
    rx_bad: int = 0
    rx_bad_signature: int = 0  # frames whose signature does not match our key
    rx_signed: int = 0  # signed frames (counted whether or not we have a key)
    rx_duplicate: int = 0  # frames dropped as repeats (lockstep replays, duplicated datagrams)
    rx_stale_position: int = 0  # LOCAL_POSITION_NED older than the newest one (reordered)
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
        sensor: Callable[[LocalState], LocalState] | None = None,
    ) -> None:
        """Open the endpoint (nothing is sent until :meth:`connect`).

        ``sensor`` (optional) maps every accepted LOCAL_POSITION_NED before it is kept, e.g. a seeded
        sensor-noise model of an experiment.
        """
        self.name = name
        self.endpoint = parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
        self.transport: Transport = open_transport(self.endpoint)
        self.mav = FastMAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self.mav.robust_parsing = True
        self.signing = bool(signing_key)
        if signing_key:
            self.mav.signing.secret_key = signing_key_from_text(signing_key)
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 1
            self.mav.signing.timestamp = int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)
        self.want_sysid, self.want_compid = sysid, compid
        self.link_timeout_s = link_timeout_s
        self.clock = clock
        self.sensor = sensor
        self.heartbeat: Heartbeat | None = None
        self.heartbeat_rx_s: float | None = None
        self.local: LocalState | None = None
        self.attitude_q: FloatArray | None = None
        self.global_pos: tuple[float, float, float] | None = None  # lat, lon, alt AMSL
        self.home: tuple[float, float, float, FloatArray] | None = None  # lat, lon, alt, local xyz of home
        self.origin_geo: tuple[float, float, float] | None = None  # GPS_GLOBAL_ORIGIN
        self.sys_status: SysStatus | None = None
        self.landed_state: int | None = None  # MAV_LANDED_STATE of EXTENDED_SYS_STATE
        self.ekf_flags: int | None = None  # EKF_STATUS_REPORT flags (ArduPilot)
        self.statustexts: collections.deque[StatusText] = collections.deque(maxlen=200)
        self.acks: dict[int, list[Message]] = {}
        self.params: dict[str, float] = {}
        self.last_rx_s = clock()
        self.counters = LinkCounters()
        self.clock_sync = ClockSync()
        #: called with every decoded message from the vehicle
        self.on_message: Callable[[Message], None] | None = None
        #: called with every STATUSTEXT of the vehicle
        self.on_statustext: Callable[[VehicleLink, StatusText], None] | None = None
        #: called with every frame in or out: (``"rx"`` / ``"tx"``, bytes, time.time()); .tlog writers, routers
        self.taps: list[Callable[[str, bytes, float], None]] = []
        #: called while waiting for an answer (COMMAND_ACK, PARAM_VALUE); keeps setpoint streams alive in
        #: realtime, and must never advance a lockstep vehicle's time (commands are answered without it)
        self.keepalive: Callable[[], None] | None = None
        #: drop frames whose sequence number was seen among the last ``SEQ_WINDOW`` (lockstep replays)
        self.dedupe = False
        #: lockstep: position targets wait for the next advance and go out in its datagram (set by the
        #: LockstepDriver; every other message is sent at once, behind them)
        self.defer_setpoints = False
        self._outbox: list[bytes] = []
        #: ``time_boot_ms`` stamp of the newest position target sent, and the target (its encoder and its
        #: field values in wire order: sent again if a lockstep vehicle says it never arrived)
        self.setpoint_stamp_ms = 0
        self._last_setpoint: tuple[FrameEncoder, tuple[Any, ...]] | None = None
        self.rx_frames = 0  # frames accepted from the autopilot component
        self.seq_rx_index: dict[int, int] = {}  # sequence number -> rx_frames index of its last arrival
        self._seen_seq: collections.deque[int] = collections.deque(maxlen=SEQ_WINDOW)
        self._t0 = clock()
        self._local_seq = 0
        self._pending: collections.deque[bytes] = collections.deque()
        self._sel = selectors.DefaultSelector()
        self._sel.register(self.transport.fileno(), selectors.EVENT_READ)

    # ----------------------------------------------------------------- plumbing
    def close(self) -> None:
        """Close the transport (deferred frames are sent first)."""
        with contextlib.suppress(OSError):
            self.flush()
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

    def send(self, msg: Message, *, defer: bool = False) -> float:
        """Encode and send one message; returns time.monotonic() after it left the socket.

        ``defer``: keep the frame and send it in front of the next message sent without ``defer``, in the
        same datagram (the lockstep driver's advance carries the tick's position target that way: one
        datagram, one wake-up of the vehicle, instead of two).
        """
        return self._send_frame(pack_frame(msg, self.mav), defer)

    def _send_encoded(self, enc: FrameEncoder, wire: tuple[Any, ...], *, defer: bool = False) -> float:
        """``send`` of the message with these field values (wire order), framed without a message object."""
        if enc.usable(self.mav):
            return self._send_frame(enc.frame(self.mav, *wire), defer)
        return self.send(enc.message(wire), defer=defer)  # a signed link: pymavlink signs it

    def _send_target(self, enc: FrameEncoder, wire: tuple[Any, ...]) -> float:
        """A position target: remembered (sent again if a lockstep vehicle says it never arrived), then sent."""
        self._last_setpoint = (enc, wire)
        return self._send_encoded(enc, wire, defer=self.defer_setpoints)

    def _send_frame(self, buf: bytes, defer: bool) -> float:
        """Send (or, with ``defer``, keep) one frame numbered with ``mav.seq``; the number moves on."""
        self.mav.seq = (self.mav.seq + 1) % 256
        self.counters.tx_messages += 1
        if self.taps:
            self._tap("tx", buf)
        if defer:
            self._outbox.append(buf)
            return self.clock()
        queued = self._take_outbox()
        if queued and len(queued) + len(buf) <= MAX_DATAGRAM_BYTES:
            buf = queued + buf
        elif queued:
            self.transport.send(queued)
        self.transport.send(buf)
        return self.clock()

    def send_raw(self, frame: bytes) -> None:
        """Send a frame someone else encoded (a ground station's, through a router) as it is; taps see it."""
        self.transport.send(frame)
        if self.taps:
            self._tap("tx", frame)

    def _tap(self, direction: str, data: bytes) -> None:
        """Hand ``data`` to every tap (a .tlog writer), stamped with the wall clock now."""
        now = time.time()
        for tap in self.taps:
            tap(direction, data, now)

    def flush(self) -> None:
        """Send the deferred frames now (nothing if there are none)."""
        queued = self._take_outbox()
        if queued:
            self.transport.send(queued)

    def _take_outbox(self) -> bytes:
        """The deferred frames, in order, as one buffer (empty if none); the outbox is empty after."""
        if not self._outbox:  # the common case, on every send: no join, no clear
            return b""
        queued = b"".join(self._outbox)
        self._outbox.clear()
        return queued

    def pump(self, *, until_position: bool = False) -> int:
        """Read and decode everything that is ready; returns the number of messages handled.

        With ``until_position`` it stops right after a datagram that carried a LOCAL_POSITION_NED and keeps
        the rest for the next call, so that a decision waiting for that state is not delayed by decoding
        the telemetry queued behind it.
        """
        n = 0
        try:
            self._pending.extend(self.transport.recv_all())
        except ConnectionError as exc:  # a TCP autopilot closed the connection
            raise LinkLostError(f"{self.name}: {exc} ({self.endpoint})") from None
        while self._pending:
            chunk = self._pending.popleft()
            if self.taps:
                self._tap("rx", chunk)
            seq_before = self._local_seq
            try:
                msgs = self.mav.parse_buffer(chunk) or []
            except Exception:  # a malformed frame: counted and dropped, the parser is reset
                self.counters.rx_bad += 1
                self._reset_parser()
                continue
            if self.transport.datagrams and self.mav.buf_len() > 0:
                # a UDP datagram ended inside a frame: drop the rest, or it would swallow the next datagram
                self.counters.rx_bad += 1
                self._reset_parser()
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    if "signature" in str(getattr(msg, "reason", "")).lower():
                        self.counters.rx_bad_signature += 1
                    else:
                        self.counters.rx_bad += 1
                    continue
                try:
                    handled = self._handle(msg)
                except (AttributeError, TypeError, ValueError, OverflowError, IndexError):
                    self.counters.rx_bad += 1  # a well-framed message with values we cannot use
                    continue
                n += handled
            if until_position and self._local_seq != seq_before:
                break
        return n

    def _reset_parser(self) -> None:
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = M.HEADER_LEN_V1 + 2

    @property
    def has_pending(self) -> bool:
        """Received datagrams not decoded yet (left by ``pump(until_position=True)``)."""
        return bool(self._pending)

    def wait(self, timeout_s: float) -> None:
        """Block until data is ready or the timeout passes, then pump."""
        if timeout_s > 0 and not self._pending:
            self._sel.select(timeout_s)
        self.pump()

    def wait_until(
        self,
        predicate: Callable[[], object],
        timeout_s: float,
        what: str,
        *,
        pump: Callable[[], None] | None = None,
    ) -> object:
        """Pump until ``predicate()`` is truthy; raises LinkLostError naming ``what`` on timeout.

        ``pump`` (optional) runs between polls, e.g. a lockstep driver advancing the vehicle's time.
        A link that cannot work (no listener, signing mismatch) raises its typed error at once.
        """
        deadline = self.clock() + timeout_s
        while True:
            self.pump()
            value = predicate()
            if value:
                return value
            self.raise_if_unusable()
            left = deadline - self.clock()
            if left <= 0:
                raise LinkLostError(f"{self.name}: no {what} within {timeout_s:.1f} s from {self.endpoint}")
            if pump is not None:
                pump()
            else:
                self._sel.select(min(left, 0.05))

    def _handle(self, msg: Message) -> int:
        """Keep what one decoded message says; returns 1 if it was the vehicle's and used, else 0."""
        mtype = msg._type  # (get_type(), get_srcSystem() ... read these: the attributes save the calls)
        header = msg._header
        src = header.srcSystem, header.srcComponent
        hb = self.heartbeat
        if mtype == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS or msg.autopilot == M.MAV_AUTOPILOT_INVALID:
                return 0
            if self.want_sysid is not None and src[0] != self.want_sysid:
                return 0
            if self.want_compid is not None and src[1] != self.want_compid:
                return 0
            if hb is not None and src != (hb.sysid, hb.compid):
                return 0
        if hb is not None and src[0] != hb.sysid:
            return 0
        if header.incompat_flags & M.MAVLINK_IFLAG_SIGNED:
            self.counters.rx_signed += 1
        # the vehicle's frames are numbered and indexed (lockstep: the completeness of an interval), its first
        # heartbeat too: it makes the vehicle known (unindexed, it looked lost, and every connect replayed an
        # interval for it)
        if src[1] == hb.compid if hb is not None else mtype == "HEARTBEAT":
            seq = header.seq
            if self.dedupe:
                if seq in self._seen_seq:
                    self.counters.rx_duplicate += 1
                    return 0
                self._seen_seq.append(seq)
            self.seq_rx_index[seq] = self.rx_frames
            self.rx_frames += 1
        now = self.clock()
        if mtype == "HEARTBEAT":
            self.heartbeat = Heartbeat(
                src[0],
                src[1],
                msg.autopilot,
                msg.type,
                msg.base_mode,
                msg.custom_mode,
                msg.system_status,
            )
            self.heartbeat_rx_s = now
        self.counters.rx_messages += 1
        self.last_rx_s = now
        if not self._addressed_to_us(msg):
            return 0  # the answer to another client on the same link (a ground station behind a router)
        if mtype == "LOCAL_POSITION_NED":
            self._on_local_position(msg, now)
        elif mtype == "COMMAND_ACK":
            self.acks.setdefault(msg.command, []).append(msg)
        elif mtype == "ATTITUDE_QUATERNION":
            q1, q2, q3, q4 = msg.q1, msg.q2, msg.q3, msg.q4
            norm2 = q1 * q1 + q2 * q2 + q3 * q3 + q4 * q4  # (NaN or inf if any part is: refused below)
            if abs(norm2 - 1.0) < 0.1:
                self.attitude_q = np.array([q1, q2, q3, q4], dtype=np.float64)
            else:
                self.counters.rx_bad += 1
        elif mtype == "GLOBAL_POSITION_INT":
            self.global_pos = (msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0)
        elif mtype == "HOME_POSITION":
            local = np.array([msg.x, msg.y, msg.z], dtype=np.float64)
            geo = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
            if (
                _valid_geo(*geo)
                and np.all(np.isfinite(local))
                and float(np.max(np.abs(local))) < MAX_ABS_VALUE
            ):
                self.home = (*geo, local)
            else:
                self.counters.rx_bad += 1
        elif mtype == "GPS_GLOBAL_ORIGIN":
            geo = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
            if _valid_geo(*geo):
                self.origin_geo = geo
            else:
                self.counters.rx_bad += 1
        elif mtype == "SYS_STATUS":
            self.sys_status = SysStatus(
                msg.onboard_control_sensors_present,
                msg.onboard_control_sensors_enabled,
                msg.onboard_control_sensors_health,
            )
        elif mtype == "EXTENDED_SYS_STATE":
            self.landed_state = int(msg.landed_state)
        elif mtype == "EKF_STATUS_REPORT":
            self.ekf_flags = int(msg.flags)
        elif mtype == "TIMESYNC":
            if msg.tc1 != 0:
                self.clock_sync.on_reply(msg.tc1, msg.ts1, now)
        elif mtype == "PARAM_VALUE":
            self.params[msg.param_id] = float(msg.param_value)
        elif mtype == "STATUSTEXT":
            st = StatusText(int(msg.severity), str(msg.text), now)
            self.statustexts.append(st)
            self.counters.statustext.append(st.text)
            del self.counters.statustext[:-50]
            if self.on_statustext is not None:
                self.on_statustext(self, st)
        if self.on_message is not None:
            self.on_message(msg)
        return 1

    def _addressed_to_us(self, msg: Message) -> bool:
        """Broadcast, or targeted at our system (and component): what MAVLink routing delivers to us."""
        ts = getattr(msg, "target_system", 0)
        if ts not in (0, self.mav.srcSystem):
            return False
        tc = getattr(msg, "target_component", 0)
        return ts == 0 or tc in (0, self.mav.srcComponent)

    def _on_local_position(self, msg: Message, now: float) -> None:
        t = msg.time_boot_ms / 1000.0
        x, y, z, vx, vy, vz = msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz
        # (abs(NaN) < ... is False: a NaN fails the test as an infinity does)
        if not (
            abs(x) < MAX_ABS_VALUE
            and abs(y) < MAX_ABS_VALUE
            and abs(z) < MAX_ABS_VALUE
            and abs(vx) < MAX_ABS_VALUE
            and abs(vy) < MAX_ABS_VALUE
            and abs(vz) < MAX_ABS_VALUE
        ):
            self.counters.rx_bad += 1  # a position no estimator reports: dropped, never steered on
            return
        newest = self.local
        if newest is not None and newest.t_vehicle_s - REBOOT_BACKSTEP_S < t <= newest.t_vehicle_s:
            self.counters.rx_stale_position += 1  # reordered or repeated: keep the newest
            return
        self._local_seq += 1
        state = LocalState(
            t,
            np.array([x, y, z], dtype=np.float64),
            np.array([vx, vy, vz], dtype=np.float64),
            now,
            self._local_seq,
        )
        self.local = self.sensor(state) if self.sensor is not None else state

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
    def armed(self) -> bool:
        """The armed bit of the latest heartbeat."""
        return self.heartbeat is not None and self.heartbeat.armed

    @property
    def mode_name(self) -> str:
        """The current mode, by name."""
        if self.heartbeat is None:
            return "?"
        return self.mode_name_of(self.heartbeat.custom_mode)

    def mode_name_of(self, custom_mode: int) -> str:
        """Name of a custom_mode value in this vehicle's numbering."""
        hb = self.heartbeat
        if hb is None:
            return f"?{custom_mode}"
        return mode_name(hb.autopilot, hb.mav_type, custom_mode)

    def mode_number(self, name: str) -> tuple[int, int]:
        """``(custom_mode, mask)`` of a mode name: the heartbeat's custom_mode & mask equals it in that mode."""
        if self.flavour == "px4":
            main, sub = px4_custom_mode(name)
            want = (main << 16) | (sub << 24)
            return want, 0xFFFF0000
        table = ARDUROVER_MODES if self.is_rover else ARDUCOPTER_MODES
        if name not in table:
            raise LinkError(f"{self.name}: mode {name!r} unknown; accepted: {', '.join(table)}")
        return table[name], 0xFFFFFFFF

    def in_mode(self, name: str) -> bool:
        """Whether the latest heartbeat shows mode ``name``."""
        if self.heartbeat is None:
            return False
        want, mask = self.mode_number(name)
        return (self.heartbeat.custom_mode & mask) == (want & mask)

    def age_s(self) -> float:
        """Seconds since the last message from the vehicle."""
        return self.clock() - self.last_rx_s

    def check_alive(self) -> None:
        """Raise LinkLostError if the vehicle has been silent longer than ``link_timeout_s``."""
        if self.age_s() > self.link_timeout_s:
            raise LinkLostError(
                f"{self.name}: vehicle silent for {self.age_s():.1f} s (link lost) on {self.endpoint}"
            )

    def last_statustext(self, *, since_s: float = -math.inf, prefix: str = "") -> StatusText | None:
        """The newest STATUSTEXT that arrived after ``since_s`` (monotonic) and starts with ``prefix``."""
        for st in reversed(self.statustexts):
            if st.rx_mono_s < since_s:
                return None
            if st.text.startswith(prefix):
                return st
        return None

    @property
    def ekf_has_position(self) -> bool | None:
        """Whether the EKF reports an absolute position it trusts (None: no EKF_STATUS_REPORT seen)."""
        if self.ekf_flags is None:
            return None
        need = M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_POS_HORIZ_ABS | M.EKF_POS_VERT_ABS
        bad = M.EKF_CONST_POS_MODE | M.EKF_UNINITIALIZED | M.EKF_GPS_GLITCHING
        return (self.ekf_flags & need) == need and not self.ekf_flags & bad

    def vehicle_time_s(self) -> float | None:
        """The vehicle's boot clock now, estimated from TIMESYNC (None before the first answer)."""
        return self.clock_sync.vehicle_now_s(self.clock())

    def geo_origin(self) -> GeoOrigin:
        """Geodetic origin of the vehicle's local NED frame: GPS_GLOBAL_ORIGIN, else from HOME_POSITION."""
        if self.origin_geo is not None:
            return GeoOrigin(*self.origin_geo)
        if self.home is not None:
            return origin_of_local_frame(*self.home)
        raise LinkError(f"{self.name}: the vehicle has not reported GPS_GLOBAL_ORIGIN or HOME_POSITION")

    def raise_if_unusable(self) -> None:
        """Raise the typed error of a link that cannot work: nobody listening, or a signing mismatch."""
        if self.transport.refused >= REFUSED_LIMIT and self.counters.rx_messages == 0:
            raise NoListenerError(
                f"{self.name}: nothing listens at {self.endpoint} (the system answers 'port unreachable'): "
                "is the vehicle running, and on that port?"
            )
        c = self.counters
        if self.signing and c.rx_bad_signature >= 3 and c.rx_bad_signature > 2 * c.rx_messages:
            raise SigningError(
                f"{self.name}: the vehicle's messages at {self.endpoint} are signed with a different key "
                f"({c.rx_bad_signature} rejected): check --signing-key"
            )

    def _diagnose_silence(self, what: str) -> LinkError:
        """The error to raise when ``what`` got no answer: signing, no listener, link lost, or a timeout."""
        self.raise_if_unusable()
        if not self.signing and self.counters.rx_signed > 0:
            said = self.last_statustext(prefix="Signing")
            hint = f' (it says "{said.text}")' if said is not None else ""
            return SigningError(
                f"{self.name}: no answer to {what}: the vehicle signs its messages and drops unsigned "
                f"commands{hint}: pass its key with --signing-key"
            )
        if self.age_s() > self.link_timeout_s:
            return LinkLostError(
                f"{self.name}: vehicle silent for {self.age_s():.1f} s (link lost) on {self.endpoint}; "
                f"no answer to {what}"
            )
        return CommandTimeoutError(f"{self.name}: no answer to {what}")

    # ----------------------------------------------------------------- handshake
    def connect(self, timeout_s: float = 10.0, *, pump: Callable[[], None] | None = None) -> Heartbeat:
        """Say hello (so a udpout peer learns us), then wait for the autopilot's heartbeat.

        ``pump`` is called while waiting (a lockstep driver advances the vehicle's time there). Fails early
        with :class:`NoListenerError` or :class:`SigningError` when that is why nothing arrives.
        """
        deadline = self.clock() + timeout_s
        while self.heartbeat is None:
            self.send_gcs_heartbeat()
            try:
                self.wait_until(
                    lambda: self.heartbeat,
                    min(0.5, max(deadline - self.clock(), 0.01)),
                    "heartbeat",
                    pump=pump,
                )
            except LinkLostError:
                if self.clock() >= deadline:
                    self.raise_if_unusable()
                    raise HeartbeatTimeoutError(
                        f"{self.name}: no autopilot heartbeat within {timeout_s:.1f} s on {self.endpoint}"
                    ) from None
        return self.heartbeat

    def send_gcs_heartbeat(self) -> None:
        """Our own 1 Hz heartbeat (autopilots' GCS failsafes count it)."""
        self.send(
            self.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
        )

    def send_timesync(self) -> None:
        """A TIMESYNC request; the answer feeds :attr:`clock_sync`."""
        self.send(self.mav.timesync_encode(0, ClockSync.request_token(self.clock())))

    # ----------------------------------------------------------------- commands
    def _wait_answer(self, timeout_s: float, done: Callable[[], _T | None]) -> _T | None:
        """Pump (and keep streams alive) until ``done()`` returns something or ``timeout_s`` passes."""
        deadline = self.clock() + timeout_s
        while True:
            value = done()
            if value is not None:
                return value
            left = deadline - self.clock()
            if left <= 0:
                return None
            if self.keepalive is not None:
                self.keepalive()
            self.wait(min(0.02, left))

    def command_long(
        self,
        command: int,
        params: tuple[float, ...] = (),
        *,
        timeout_s: float = 0.5,
        retries: int = 3,
        as_int: tuple[int, int, int] | None = None,
    ) -> Message:
        """Send COMMAND_LONG and wait for its ACK (retrying with the confirmation counter).

        ``as_int = (frame, x, y)`` sends COMMAND_INT instead: params 1-4 and 7 (z) as given, x and y integers
        (latitude / longitude in 1e7 degrees).

        A refusal raises :class:`CommandRefusedError` carrying the autopilot's reason (the STATUSTEXT that
        came with it). No answer: :class:`SigningError`, :class:`NoListenerError`, :class:`LinkLostError`
        or :class:`CommandTimeoutError`, whichever explains it.
        """
        p = (list(params) + [0.0] * 7)[:7]
        name = _enum_name("MAV_CMD", command)
        sysid, compid = self.target
        sent_s = self.clock()

        def ack() -> Message | None:
            for a in self.acks.pop(command, []):
                if a.result != M.MAV_RESULT_IN_PROGRESS:
                    return a
            return None

        for attempt in range(retries + 1):
            self.acks.pop(command, None)
            if as_int is None:
                self.send(self.mav.command_long_encode(sysid, compid, command, attempt, *p))
            else:
                frame, x, y = as_int
                self.send(
                    self.mav.command_int_encode(sysid, compid, frame, command, 0, 0, *p[:4], x, y, p[6])
                )
            got = self._wait_answer(timeout_s, ack)
            if got is None:
                continue
            result = got.result
            if result != M.MAV_RESULT_ACCEPTED:
                said = self._wait_answer(REASON_WAIT_S, lambda: self.last_statustext(since_s=sent_s))
                reason = said.text if said is not None else None
                raise CommandRefusedError(self.name, name, _enum_name("MAV_RESULT", result), reason)
            return got
        raise self._diagnose_silence(f"{name} after {retries + 1} attempts")

    def set_param(self, name: str, value: float, *, timeout_s: float = 1.0, retries: int = 3) -> float:
        """PARAM_SET and wait for the PARAM_VALUE echo; returns the value the autopilot kept."""
        sysid, compid = self.target
        for _ in range(retries + 1):
            self.params.pop(name, None)
            self.send(
                self.mav.param_set_encode(sysid, compid, name.encode(), float(value), M.MAV_PARAM_TYPE_REAL32)
            )
            got = self._wait_answer(timeout_s, lambda: self.params.get(name))
            if got is not None:
                return got
        raise self._diagnose_silence(f"PARAM_SET {name} = {value}")

    def get_param(self, name: str, *, timeout_s: float = 1.0, retries: int = 1) -> float:
        """PARAM_REQUEST_READ by name."""
        sysid, compid = self.target
        for _ in range(retries + 1):
            self.params.pop(name, None)
            self.send(self.mav.param_request_read_encode(sysid, compid, name.encode(), -1))
            got = self._wait_answer(timeout_s, lambda: self.params.get(name))
            if got is not None:
                return got
        raise CommandTimeoutError(f"{self.name}: no PARAM_VALUE for {name} (does this autopilot have it?)")

    def request_interval(self, message_id: int, rate_hz: float, *, required: bool = True) -> None:
        """SET_MESSAGE_INTERVAL for one message (``rate_hz <= 0`` stops it).

        Refused or unanswered: an optional request (``required=False``, a rate that is merely nicer to have)
        is dropped; a required one falls back on ArduPilot to REQUEST_DATA_STREAM for the stream group that
        carries the message (position, attitude), and otherwise raises.
        """
        interval_us = -1 if rate_hz <= 0 else int(1e6 / rate_hz)
        try:
            self.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, (message_id, interval_us))
        except (CommandRefusedError, CommandTimeoutError):
            if not required:
                return
            stream = _DATA_STREAM_OF.get(message_id)
            if self.flavour != "ardupilot" or stream is None:
                raise
            sysid, compid = self.target
            self.send(self.mav.request_data_stream_encode(sysid, compid, stream, round(rate_hz), 1))

    def request_message(self, message_id: int) -> None:
        """MAV_CMD_REQUEST_MESSAGE (the answer arrives as telemetry)."""
        self.command_long(M.MAV_CMD_REQUEST_MESSAGE, (message_id,))

    def send_set_mode(self, name: str) -> None:
        """DO_SET_MODE for mode ``name`` and wait for its ACK (not for the heartbeat)."""
        if self.flavour == "px4":
            main, sub = px4_custom_mode(name)
            params: tuple[float, ...] = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)
        else:
            want, _ = self.mode_number(name)
            params = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, want)
        self.command_long(M.MAV_CMD_DO_SET_MODE, params)

    def set_mode(self, name: str, *, timeout_s: float = 3.0, pump: Callable[[], None] | None = None) -> None:
        """Set a mode by name (``GUIDED``, ``BRAKE``, ``HOLD``; PX4 ``OFFBOARD``, ``AUTO.LOITER``...).

        Waits for the heartbeat to show it (``pump`` runs while waiting: a lockstep driver advances time).
        """
        self.mode_number(name)  # unknown names fail before anything is sent
        self.send_set_mode(name)
        self.wait_until(lambda: self.in_mode(name), timeout_s, f"heartbeat in mode {name}", pump=pump)

    def arm(
        self, *, force: bool = False, pump: Callable[[], None] | None = None, timeout_s: float = 3.0
    ) -> None:
        """Arm (waits for the armed bit)."""
        self.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, (1, 21196 if force else 0))
        self.wait_until(lambda: self.armed, timeout_s, "armed heartbeat", pump=pump)

    def disarm(self, *, force: bool = False) -> None:
        """Disarm."""
        self.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196 if force else 0))

    def takeoff(self, alt_m: float) -> None:
        """MAV_CMD_NAV_TAKEOFF to ``alt_m`` above home (ArduPilot semantics of param 7)."""
        self.command_long(M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, alt_m))

    def reset_lockstep_vehicle(
        self,
        home: tuple[float, float, float, float],
        *,
        seed: int = 0,
        thrust_scale: float = 1.0,
        motor_tau_scale: float = 1.0,
    ) -> None:
        """perimeter-sim in lockstep back to boot at ``home`` (lat, lon, alt, heading), reseeded.

        MAV_CMD_USER_2 (31011) as COMMAND_INT (docs/sim-mavlink.md, "Reset"); the vehicle forgets every link,
        this one included: close it and connect anew for the next game.
        """
        lat, lon, alt, heading = home
        self.command_long(
            MAV_CMD_LOCKSTEP_RESET,
            (heading, float(seed), thrust_scale, motor_tau_scale, 0.0, 0.0, alt),
            as_int=(M.MAV_FRAME_GLOBAL, round(lat * 1e7), round(lon * 1e7)),
            timeout_s=2.0,
        )

    def run_prearm_checks(self) -> None:
        """MAV_CMD_RUN_PREARM_CHECKS: the autopilot reports what fails as STATUSTEXT (best effort)."""
        with contextlib.suppress(LinkError):
            self.command_long(M.MAV_CMD_RUN_PREARM_CHECKS, (), retries=0)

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
        self._send_encoded(_COMMAND_LONG, (*params, MAV_CMD_LOCKSTEP_ADVANCE, sysid, compid, attempt % 256))

    def advance_done(self) -> bool:
        """True once the ACK of the last advance arrived (all of the interval's telemetry is in)."""
        return bool(self.acks.get(MAV_CMD_LOCKSTEP_ADVANCE))

    def resend_last_setpoint(self) -> None:
        """Send the last position target again (same stamp; re-encoded, so a signed link accepts it)."""
        if self._last_setpoint is not None:
            self._send_encoded(*self._last_setpoint)

    # ----------------------------------------------------------------- setpoints
    def _next_stamp(self) -> int:
        """A ``time_boot_ms`` for the next target: ms since this link opened, strictly increasing."""
        wall = int((self.clock() - self._t0) * 1000) % STAMP_MOD
        self.setpoint_stamp_ms = max(wall, self.setpoint_stamp_ms + 1) % STAMP_MOD or 1
        return self.setpoint_stamp_ms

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
