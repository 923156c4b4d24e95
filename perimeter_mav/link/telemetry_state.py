"""What a link keeps of its vehicle: the vehicle's frames admitted, and what they say, by message type.

:meth:`TelemetryState.handle` takes one decoded message. First whether it is the vehicle's: the autopilot's
heartbeat makes the vehicle known (system and component, found or given); after that only its system is
listened to. The autopilot component's frames are numbered by arrival and, in lockstep, de-duplicated by
sequence number (a replayed interval is dropped, and the lockstep driver can tell whether an interval
arrived whole). Then, for a message addressed to us (or broadcast), the handler of its type in
:attr:`TelemetryState.HANDLERS` keeps what it says:

- the newest LOCAL_POSITION_NED by the vehicle's own time (an older one arriving late never replaces a
  newer one; a nonsense value is counted and dropped, never steered on),
- the heartbeat (mode, armed bit; the vehicle's :class:`~perimeter_mav.link.profiles.AutopilotProfile` and
  mode numbering follow from it), SYS_STATUS (pre-arm health), EXTENDED_SYS_STATE (landed state),
  EKF_STATUS_REPORT, the attitude, the geodetic position, home and origin,
- COMMAND_ACKs and PARAM_VALUEs for the commands waiting on them (a parameter's value decoded by its type:
  PX4 sends integers bytewise, ArduPilot as a float of the value), the MISSION_* answers for a mission
  transaction (:mod:`perimeter_mav.link.missions`), every STATUSTEXT with its severity (PX4's chunks of
  50 characters joined, its trailing tab dropped), and TIMESYNC answers for the vehicle's clock
  (:mod:`perimeter_mav.link.clocksync`),
- what a preflight and the fence watch read: GPS_RAW_INT, the battery of SYS_STATUS, ESTIMATOR_STATUS
  (PX4's estimator flags), FENCE_STATUS (ArduPilot), and a STATUSTEXT in which the autopilot reports a
  fence breach (its profile's words).

A new message is one handler and one entry of the table. No I/O here: the state can be fed by hand.
"""

from __future__ import annotations

import collections
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Self

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.channel import LinkCounters
from perimeter_mav.link.clocksync import ClockSync
from perimeter_mav.link.errors import LinkError
from perimeter_mav.link.frames import origin_of_local_frame
from perimeter_mav.link.profiles import (
    COPTER_MODES,
    AutopilotProfile,
    ModeNumbering,
    find_profile,
    is_ground_type,
    modes_for,
)
from perimeter_mav.mavwire import mavlink2 as M

FloatArray = NDArray[np.float64]
Flavour = Literal["ardupilot", "px4", "unknown"]
Message = Any  # pymavlink's MAVLink_message: the library is untyped, so its fields are Any
Handler = Callable[["TelemetryState", Message, float], None]

SEQ_WINDOW = 64  # frames whose sequence numbers count as "seen" for lockstep de-duplication
REBOOT_BACKSTEP_S = 10.0  # a position this much older than the newest means the vehicle rebooted
MAX_ABS_VALUE = 1e6  # m, m/s: beyond this a received position or velocity is nonsense
SEVERITY_NAMES = ("emergency", "alert", "critical", "error", "warning", "notice", "info", "debug")
#: the message types that carry a target (all others are broadcast)
TARGETED_TYPES = frozenset(c.msgname for c in M.mavlink_map.values() if "target_system" in c.fieldnames)
#: the MISSION_* answers a mission transaction waits for (kept in ``mission_inbox``)
MISSION_ANSWERS = (
    "MISSION_REQUEST",
    "MISSION_REQUEST_INT",
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ACK",
)
STATUSTEXT_CHUNK = 50  # characters of one STATUSTEXT; a longer text comes in chunks sharing an ``id``
# MAV_PARAM_TYPE -> struct format of the integer a bytewise-encoded value carries in its float's bytes
_INT_FORMATS = {
    M.MAV_PARAM_TYPE_UINT8: "<B",
    M.MAV_PARAM_TYPE_INT8: "<b",
    M.MAV_PARAM_TYPE_UINT16: "<H",
    M.MAV_PARAM_TYPE_INT16: "<h",
    M.MAV_PARAM_TYPE_UINT32: "<I",
    M.MAV_PARAM_TYPE_INT32: "<i",
}


def decode_param_value(raw: float, param_type: int, *, bytewise: bool) -> float:
    """A PARAM_VALUE's number: a float as it is, an integer type by the stack's encoding.

    ``bytewise`` (PX4, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE): the integer's bytes fill the float's
    four (an INT32 of 2 arrives as the float 2.8e-45); otherwise (ArduPilot, C cast) the float is the value.
    """
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None or not bytewise:
        return float(raw)
    four = struct.pack("<f", raw)
    return float(struct.unpack(fmt, four[: struct.calcsize(fmt)])[0])


def encode_param_value(value: float, param_type: int, *, bytewise: bool) -> float:
    """The float field of a PARAM_SET carrying ``value`` as ``param_type`` (the inverse of the decoding)."""
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None:
        return float(value)
    as_int = round(value)
    if not bytewise:
        return float(as_int)
    raw = struct.pack(fmt, as_int).ljust(4, b"\0")
    return float(struct.unpack("<f", raw)[0])


def _valid_geo(lat_deg: float, lon_deg: float, alt_m: float) -> bool:
    """A usable geodetic origin: finite, on the globe, not the 0/0 'not set' placeholder."""
    return (
        all(math.isfinite(v) for v in (lat_deg, lon_deg, alt_m))
        and abs(lat_deg) <= 90.0
        and abs(lon_deg) <= 180.0
        and abs(alt_m) < 1e5
        and (lat_deg, lon_deg) != (0.0, 0.0)
    )


@dataclass(frozen=True, slots=True)
class LocalState:
    """Latest LOCAL_POSITION_NED, with the vehicle's timestamp and when it arrived here."""

    t_vehicle_s: float  # time_boot_ms / 1000 of the vehicle
    pos_ned_m: FloatArray  # (3,)
    vel_ned_mps: FloatArray  # (3,)
    rx_mono_s: float  # the link's clock (time.monotonic()) at arrival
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
    """SYS_STATUS sensor bitmasks (MAV_SYS_STATUS_SENSOR) and the battery it reports."""

    present: int
    enabled: int
    health: int
    voltage_battery_v: float | None = None  # None: not reported (UINT16_MAX)
    battery_remaining_pct: int | None = None  # None: not reported (-1)

    def sensor_state(self, bit: int) -> str:
        """``"absent"``, ``"disabled"``, ``"healthy"`` or ``"unhealthy"``: one sensor bit as the stack says it."""
        if not self.present & bit:
            return "absent"
        if not self.enabled & bit:
            return "disabled"
        return "healthy" if self.health & bit else "unhealthy"

    @property
    def prearm_ok(self) -> bool | None:
        """The autopilot's own pre-arm verdict (None if it does not report it)."""
        bit = M.MAV_SYS_STATUS_PREARM_CHECK
        if not self.present & bit:
            return None
        return bool(self.health & bit)


@dataclass(frozen=True, slots=True)
class GpsFix:
    """GPS_RAW_INT: fix type (GPS_FIX_TYPE), satellites, HDOP / VDOP (None: unknown), arrival time here."""

    fix_type: int
    satellites: int | None
    hdop: float | None
    vdop: float | None
    rx_mono_s: float


@dataclass(frozen=True, slots=True)
class FenceStatus:
    """FENCE_STATUS (ArduPilot): breached now, how often, what (FENCE_BREACH), the mitigation, arrival time."""

    breached: bool
    breach_count: int
    breach_type: int
    mitigation: int  # FENCE_MITIGATE: 0 unknown, 1 none, 2 the autopilot limits the velocity (AC_Avoid)
    rx_mono_s: float


def estimator_trusts_position(flags: int, *, px4: bool = False) -> bool:
    """EKF_STATUS_REPORT / ESTIMATOR_STATUS flags (the same low bits): attitude, velocity, an absolute position.

    And none of constant-position mode, uninitialised, GPS glitching. ``px4``: ESTIMATOR_STATUS of PX4's
    EKF2, whose CONST_POS_MODE bit also means "vehicle at rest" (``vehicle_at_rest`` in
    ``Ekf::get_ekf_soln_status``: set on the ground with a good GPS position) and is no fault there; bit 10
    is its GPS glitch.
    """
    need = M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_POS_HORIZ_ABS | M.EKF_POS_VERT_ABS
    bad = M.EKF_UNINITIALIZED | M.EKF_GPS_GLITCHING | (0 if px4 else M.EKF_CONST_POS_MODE)
    return (flags & need) == need and not flags & bad


class TelemetryState:
    """The vehicle as its frames describe it (see the module docstring)."""

    def __init__(
        self,
        *,
        name: str,
        own_id: tuple[int, int],
        sysid: int | None,
        compid: int | None,
        counters: LinkCounters,
        clock: Callable[[], float],
        sensor: Callable[[LocalState], LocalState] | None,
    ) -> None:
        """Nothing known yet; ``own_id`` is our (system, component), to which targeted messages must be sent.

        ``sysid`` / ``compid`` (optional): listen only to that autopilot. ``sensor`` (optional) maps every
        accepted LOCAL_POSITION_NED before it is kept, e.g. a seeded sensor-noise model of an experiment.
        """
        self.name = name
        self.own_system, self.own_component = own_id
        self.want_sysid, self.want_compid = sysid, compid
        self.counters = counters
        self.clock = clock
        self.sensor = sensor
        self.heartbeat: Heartbeat | None = None
        self.heartbeat_rx_s: float | None = None
        #: the vehicle's profile, from its heartbeat (None before it, or for a stack without a profile)
        self.profile: AutopilotProfile | None = None
        #: how the vehicle numbers its modes (ArduCopter's until a heartbeat says otherwise)
        self.modes: ModeNumbering = COPTER_MODES
        self.local: LocalState | None = None
        self.attitude_q: FloatArray | None = None
        self.global_pos: tuple[float, float, float] | None = None  # lat, lon, alt AMSL
        self.home: tuple[float, float, float, FloatArray] | None = None  # lat, lon, alt, local xyz of home
        self.origin_geo: tuple[float, float, float] | None = None  # GPS_GLOBAL_ORIGIN
        self.sys_status: SysStatus | None = None
        self.landed_state: int | None = None  # MAV_LANDED_STATE of EXTENDED_SYS_STATE
        self.ekf_flags: int | None = None  # EKF_STATUS_REPORT flags (ArduPilot)
        self.estimator_flags: int | None = None  # ESTIMATOR_STATUS flags (PX4; the same bits)
        self.estimator_pos_accuracy_m: float | None = None  # ESTIMATOR_STATUS pos_horiz_accuracy
        self.gps: GpsFix | None = None
        self.fence_status: FenceStatus | None = None
        #: the newest STATUSTEXT in which the autopilot reports a fence breach (its profile's words)
        self.fence_breach_text: StatusText | None = None
        self.statustexts: collections.deque[StatusText] = collections.deque(maxlen=200)
        self._chunks: tuple[int, int, list[str]] | None = None  # a chunked STATUSTEXT: id, severity, parts
        self.acks: dict[int, list[Message]] = {}
        self.params: dict[str, float] = {}
        self.param_types: dict[str, int] = {}  # MAV_PARAM_TYPE of each parameter read
        #: MISSION_* answers to us, oldest first (a mission transaction takes them: link.missions)
        self.mission_inbox: collections.deque[Message] = collections.deque(maxlen=64)
        self.last_rx_s = clock()
        self.clock_sync = ClockSync()
        #: ``ts1`` of the newest TIMESYNC answer: the request it echoes (a lockstep input barrier waits on it)
        self.timesync_echo_ns = 0
        #: called with every decoded message from the vehicle
        self.on_message: Callable[[Message], None] | None = None
        #: called with every STATUSTEXT of the vehicle
        self.on_statustext: Callable[[Self, StatusText], None] | None = None
        #: drop frames whose sequence number was seen among the last ``SEQ_WINDOW`` (lockstep replays)
        self.dedupe = False
        self.rx_frames = 0  # frames accepted from the autopilot component
        self.seq_rx_index: dict[int, int] = {}  # sequence number -> rx_frames index of its last arrival
        self.positions_accepted = 0  # LOCAL_POSITION_NED kept so far (LocalState.seq of the newest)
        #: message id -> how many the vehicle sent us (which streams it pushes: runner.streams stops the rest)
        self.rx_ids: dict[int, int] = {}
        self._seen_seq: collections.deque[int] = collections.deque(maxlen=SEQ_WINDOW)

    # ----------------------------------------------------------------- admission and dispatch
    def handle(self, msg: Message) -> int:
        """Keep what one decoded message says; returns 1 if it was the vehicle's and used, else 0."""
        mtype = msg._type  # (get_type(), get_srcSystem() ... read these: the attributes save the calls)
        header = msg._header
        sysid, compid = header.srcSystem, header.srcComponent
        hb = self.heartbeat
        if mtype == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS or msg.autopilot == M.MAV_AUTOPILOT_INVALID:
                return 0
            if self.want_sysid is not None and sysid != self.want_sysid:
                return 0
            if self.want_compid is not None and compid != self.want_compid:
                return 0
            if hb is not None and (sysid != hb.sysid or compid != hb.compid):
                return 0
        if hb is not None and sysid != hb.sysid:
            return 0
        if header.incompat_flags & M.MAVLINK_IFLAG_SIGNED:
            self.counters.rx_signed += 1
        # the vehicle's frames are numbered and indexed (lockstep: the completeness of an interval), its first
        # heartbeat too: it makes the vehicle known (unindexed, it looked lost, and every connect replayed an
        # interval for it)
        if compid == hb.compid if hb is not None else mtype == "HEARTBEAT":
            seq = header.seq
            if self.dedupe:
                if seq in self._seen_seq:
                    self.counters.rx_duplicate += 1
                    return 0
                self._seen_seq.append(seq)
            self.seq_rx_index[seq] = self.rx_frames
            self.rx_frames += 1
        now = self.clock()
        self.counters.rx_messages += 1
        self.last_rx_s = now
        ids, mid = self.rx_ids, header.msgId
        ids[mid] = ids.get(mid, 0) + 1
        if mtype in TARGETED_TYPES and not self._addressed_to_us(msg):
            return 0  # the answer to another client on the same link (a ground station behind a router)
        handler = self.HANDLERS.get(mtype)
        if handler is not None:
            handler(self, msg, now)
        if self.on_message is not None:
            self.on_message(msg)
        return 1

    def _addressed_to_us(self, msg: Message) -> bool:
        """Broadcast, or targeted at our system (and component): what MAVLink routing delivers to us."""
        ts = msg.target_system
        if ts not in (0, self.own_system):
            return False
        tc = getattr(msg, "target_component", 0)
        return ts == 0 or tc in (0, self.own_component)

    # ----------------------------------------------------------------- the handlers, by message type
    def _on_heartbeat(self, msg: Message, now: float) -> None:
        header = msg._header
        autopilot, mav_type = msg.autopilot, msg.type
        self.heartbeat = Heartbeat(
            header.srcSystem,
            header.srcComponent,
            autopilot,
            mav_type,
            msg.base_mode,
            msg.custom_mode,
            msg.system_status,
        )
        self.heartbeat_rx_s = now
        self.profile = find_profile(autopilot, mav_type)
        self.modes = modes_for(autopilot, mav_type)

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
        self.positions_accepted += 1
        state = LocalState(
            t,
            np.array([x, y, z], dtype=np.float64),
            np.array([vx, vy, vz], dtype=np.float64),
            now,
            self.positions_accepted,
        )
        self.local = self.sensor(state) if self.sensor is not None else state

    def _on_command_ack(self, msg: Message, now: float) -> None:
        self.acks.setdefault(msg.command, []).append(msg)

    def _on_attitude_quaternion(self, msg: Message, now: float) -> None:
        q1, q2, q3, q4 = msg.q1, msg.q2, msg.q3, msg.q4
        norm2 = q1 * q1 + q2 * q2 + q3 * q3 + q4 * q4  # (NaN or inf if any part is: refused below)
        if abs(norm2 - 1.0) < 0.1:
            self.attitude_q = np.array([q1, q2, q3, q4], dtype=np.float64)
        else:
            self.counters.rx_bad += 1

    def _on_global_position(self, msg: Message, now: float) -> None:
        self.global_pos = (msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0)

    def _on_home_position(self, msg: Message, now: float) -> None:
        local = np.array([msg.x, msg.y, msg.z], dtype=np.float64)
        geo = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        if _valid_geo(*geo) and np.all(np.isfinite(local)) and float(np.max(np.abs(local))) < MAX_ABS_VALUE:
            self.home = (*geo, local)
        else:
            self.counters.rx_bad += 1

    def _on_gps_global_origin(self, msg: Message, now: float) -> None:
        geo = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        if _valid_geo(*geo):
            self.origin_geo = geo
        else:
            self.counters.rx_bad += 1

    def _on_sys_status(self, msg: Message, now: float) -> None:
        mv, remaining = msg.voltage_battery, msg.battery_remaining
        self.sys_status = SysStatus(
            msg.onboard_control_sensors_present,
            msg.onboard_control_sensors_enabled,
            msg.onboard_control_sensors_health,
            None if mv == 65535 else mv / 1000.0,
            None if remaining < 0 else int(remaining),
        )

    def _on_extended_sys_state(self, msg: Message, now: float) -> None:
        self.landed_state = int(msg.landed_state)

    def _on_ekf_status_report(self, msg: Message, now: float) -> None:
        self.ekf_flags = int(msg.flags)

    def _on_estimator_status(self, msg: Message, now: float) -> None:
        self.estimator_flags = int(msg.flags)
        self.estimator_pos_accuracy_m = float(msg.pos_horiz_accuracy)

    def _on_gps_raw_int(self, msg: Message, now: float) -> None:
        sats = int(msg.satellites_visible)
        self.gps = GpsFix(
            int(msg.fix_type),
            None if sats == 255 else sats,
            None if msg.eph == 65535 else msg.eph / 100.0,
            None if msg.epv == 65535 else msg.epv / 100.0,
            now,
        )

    def _on_fence_status(self, msg: Message, now: float) -> None:
        self.fence_status = FenceStatus(
            bool(msg.breach_status),
            int(msg.breach_count),
            int(msg.breach_type),
            int(msg.breach_mitigation),
            now,
        )

    def _on_mission_answer(self, msg: Message, now: float) -> None:
        self.mission_inbox.append(msg)

    def _on_timesync(self, msg: Message, now: float) -> None:
        if msg.tc1 != 0:
            self.clock_sync.on_reply(msg.tc1, msg.ts1, now)
            self.timesync_echo_ns = int(msg.ts1)

    def _on_param_value(self, msg: Message, now: float) -> None:
        ptype = int(msg.param_type)
        bytewise = self.profile is not None and self.profile.params_bytewise
        self.param_types[msg.param_id] = ptype
        self.params[msg.param_id] = decode_param_value(msg.param_value, ptype, bytewise=bytewise)

    def _on_statustext(self: Self, msg: Message, now: float) -> None:
        text, severity, chunk_id = str(msg.text), int(msg.severity), int(getattr(msg, "id", 0))
        pending = self._chunks
        if pending is not None and pending[0] != chunk_id:  # a chunked text whose last part never came
            self._chunks = None
            self._keep_statustext(pending[1], "".join(pending[2]), now)
        if chunk_id:  # PX4: a text over 50 characters, in parts sharing an id; the last one is shorter
            parts = self._chunks[2] if self._chunks is not None else []
            parts.append(text)
            if len(text) >= STATUSTEXT_CHUNK:
                self._chunks = (chunk_id, severity, parts)
                return
            self._chunks = None
            text = "".join(parts)
        self._keep_statustext(severity, text, now)

    def _keep_statustext(self: Self, severity: int, text: str, now: float) -> None:
        st = StatusText(severity, text.rstrip(), now)  # PX4 ends most of its texts with a tab
        self.statustexts.append(st)
        self.counters.statustext.append(st.text)
        del self.counters.statustext[:-50]
        if self.profile is not None and self.profile.is_fence_breach_text(st.text):
            self.fence_breach_text = st
        if self.on_statustext is not None:
            self.on_statustext(self, st)

    #: message type -> what keeps it (a type without an entry is counted and passed to ``on_message`` only)
    HANDLERS: ClassVar[dict[str, Handler]] = {
        "HEARTBEAT": _on_heartbeat,
        "LOCAL_POSITION_NED": _on_local_position,
        "COMMAND_ACK": _on_command_ack,
        "ATTITUDE_QUATERNION": _on_attitude_quaternion,
        "GLOBAL_POSITION_INT": _on_global_position,
        "HOME_POSITION": _on_home_position,
        "GPS_GLOBAL_ORIGIN": _on_gps_global_origin,
        "SYS_STATUS": _on_sys_status,
        "EXTENDED_SYS_STATE": _on_extended_sys_state,
        "EKF_STATUS_REPORT": _on_ekf_status_report,
        "ESTIMATOR_STATUS": _on_estimator_status,
        "GPS_RAW_INT": _on_gps_raw_int,
        "FENCE_STATUS": _on_fence_status,
        "TIMESYNC": _on_timesync,
        "PARAM_VALUE": _on_param_value,
        "STATUSTEXT": _on_statustext,
        **dict.fromkeys(MISSION_ANSWERS, _on_mission_answer),
    }

    # ----------------------------------------------------------------- what it adds up to
    @property
    def target(self) -> tuple[int, int]:
        """The autopilot's (sysid, compid); broadcast (0, 0) until its heartbeat is known."""
        if self.heartbeat is None:
            return (self.want_sysid or 0, self.want_compid or 0)
        return self.heartbeat.sysid, self.heartbeat.compid

    @property
    def flavour(self) -> Flavour:
        """Autopilot flavour from the heartbeat (``"unknown"`` before it, or for a stack without a profile)."""
        return "unknown" if self.profile is None else self.profile.flavour

    @property
    def is_rover(self) -> bool:
        """True for ground vehicles (MAV_TYPE_GROUND_ROVER / SURFACE_BOAT)."""
        return self.heartbeat is not None and is_ground_type(self.heartbeat.mav_type)

    @property
    def armed(self) -> bool:
        """The armed bit of the latest heartbeat."""
        return self.heartbeat is not None and self.heartbeat.armed

    @property
    def mode_name(self) -> str:
        """The current mode, by name."""
        if self.heartbeat is None:
            return "?"
        return self.modes.name_of(self.heartbeat.custom_mode)

    def mode_name_of(self, custom_mode: int) -> str:
        """Name of a custom_mode value in this vehicle's numbering."""
        if self.heartbeat is None:
            return f"?{custom_mode}"
        return self.modes.name_of(custom_mode)

    def mode_number(self, name: str) -> tuple[int, int]:
        """``(custom_mode, mask)`` of a mode name: the heartbeat's custom_mode & mask equals it in that mode."""
        number = self.modes.number(name)
        if number is None:
            raise self.unknown_mode(name)
        return number

    def unknown_mode(self, name: str) -> LinkError:
        """The error for a mode name this vehicle's numbering does not have (it lists the names it has)."""
        return LinkError(f"{self.name}: mode {name!r} unknown; accepted: {', '.join(self.modes.names)}")

    def in_mode(self, name: str) -> bool:
        """Whether the latest heartbeat shows mode ``name``."""
        if self.heartbeat is None:
            return False
        want, mask = self.mode_number(name)
        return (self.heartbeat.custom_mode & mask) == (want & mask)

    def age_s(self) -> float:
        """Seconds since the last message from the vehicle."""
        return self.clock() - self.last_rx_s

    def last_statustext(self, *, since_s: float = -math.inf, prefix: str = "") -> StatusText | None:
        """The newest STATUSTEXT that arrived after ``since_s`` (the link's clock) and starts with ``prefix``."""
        for st in reversed(self.statustexts):
            if st.rx_mono_s < since_s:
                return None
            if st.text.startswith(prefix):
                return st
        return None

    @property
    def ekf_has_position(self) -> bool | None:
        """Whether the EKF reports an absolute position it trusts (None: no EKF_STATUS_REPORT seen)."""
        return None if self.ekf_flags is None else estimator_trusts_position(self.ekf_flags)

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
