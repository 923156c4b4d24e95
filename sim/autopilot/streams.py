"""Telemetry streams: the default rates, the per-link schedule, and the requests that change it.

Rates are per link (as ArduPilot keeps them per serial port and PX4 per MAVLink instance) and in sim time,
so lockstep runs are deterministic: :class:`StreamSchedule` is one link's. :class:`StreamRequests`
answers REQUEST_DATA_STREAM (ArduPilot's stream groups) and the SET_MESSAGE_INTERVAL /
GET_MESSAGE_INTERVAL commands, always on the schedule of the link the request came in on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING

from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.flavour import param_int
from sim.autopilot.messages import Handled, MsgId, Reply, ack, addressed_to

if TYPE_CHECKING:
    from sim.autopilot.core import Autopilot

#: Default stream rates in Hz (sim time).
DEFAULT_RATES_HZ: Mapping[MsgId, float] = MappingProxyType(
    {
        mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        mav.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
        mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
        mav.MAVLINK_MSG_ID_ATTITUDE: 10.0,
        mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
        mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
        mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
        mav.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
        mav.MAVLINK_MSG_ID_ODOMETRY: 10.0,
        mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 5.0,
        mav.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
        mav.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    }
)
#: Messages a client may additionally stream or request (REQUEST_MESSAGE / SET_MESSAGE_INTERVAL).
OPTIONAL_MSGS: tuple[MsgId, ...] = (
    mav.MAVLINK_MSG_ID_HOME_POSITION,
    mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
    mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    mav.MAVLINK_MSG_ID_SYSTEM_TIME,
    mav.MAVLINK_MSG_ID_FENCE_STATUS,  # (ArduPilot only: PX4 has no such message and sends nothing)
    mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS,  # (PX4 only)
)
#: ArduPilot REQUEST_DATA_STREAM groups.
DATA_STREAM_GROUPS: Mapping[int, tuple[MsgId, ...]] = MappingProxyType(
    {
        mav.MAV_DATA_STREAM_EXTENDED_STATUS: (
            mav.MAVLINK_MSG_ID_SYS_STATUS,
            mav.MAVLINK_MSG_ID_GPS_RAW_INT,
            mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
            mav.MAVLINK_MSG_ID_FENCE_STATUS,
        ),
        mav.MAV_DATA_STREAM_POSITION: (
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        ),
        mav.MAV_DATA_STREAM_EXTRA1: (mav.MAVLINK_MSG_ID_ATTITUDE, mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION),
        mav.MAV_DATA_STREAM_EXTRA2: (mav.MAVLINK_MSG_ID_VFR_HUD,),
        mav.MAV_DATA_STREAM_EXTRA3: (
            mav.MAVLINK_MSG_ID_BATTERY_STATUS,
            mav.MAVLINK_MSG_ID_ODOMETRY,
            mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
        ),
    }
)


class StreamSchedule:
    """Per-message stream intervals and due times, in sim time.

    A schedule made at boot sends every default stream at t = 0; one made later for a link that appears at
    ``joined_s`` keeps the vehicle's grid (stream k of interval T at k T) and starts at the next point of it
    after ``joined_s``, so a link sees the same instants whenever it joined.
    """

    def __init__(
        self, tick_s: float, joined_s: float | None = None, rates_hz: Mapping[MsgId, float] | None = None
    ):
        self.tick_s = tick_s
        self.defaults_hz = DEFAULT_RATES_HZ if rates_hz is None else rates_hz
        self.interval_s: dict[MsgId, float] = {k: 1.0 / v for k, v in self.defaults_hz.items()}
        if joined_s is None:
            self._next_due_s: dict[MsgId, float] = dict.fromkeys(self.interval_s, 0.0)
        else:
            self._next_due_s = {
                k: (math.floor(joined_s / iv + 1e-9) + 1) * iv for k, iv in self.interval_s.items()
            }
        self._changed()

    def _changed(self) -> None:
        """After the schedule's entries changed: their order by id, and the earliest due time."""
        self._order = sorted(self._next_due_s)
        self._earliest_s = min(self._next_due_s.values(), default=math.inf)

    def set_interval_us(self, msg_id: MsgId, interval_us: float, now_s: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, > 0 interval in microseconds."""
        if msg_id not in self.defaults_hz and msg_id not in OPTIONAL_MSGS:
            return False
        if interval_us < 0 or (interval_us == 0 and msg_id not in self.defaults_hz):
            self.interval_s.pop(msg_id, None)
            self._next_due_s.pop(msg_id, None)
            self._changed()
            return True
        if interval_us == 0:
            interval = 1.0 / self.defaults_hz[msg_id]
        else:
            interval = max(self.tick_s, interval_us * 1e-6)
        self.interval_s[msg_id] = interval
        self._next_due_s[msg_id] = now_s
        self._changed()
        return True

    def set_rate_hz(self, msg_id: MsgId, rate_hz: float, now_s: float) -> None:
        """REQUEST_DATA_STREAM semantics: rate 0 stops the stream."""
        if rate_hz <= 0:
            self.set_interval_us(msg_id, -1, now_s)
        else:
            self.set_interval_us(msg_id, 1e6 / rate_hz, now_s)

    def interval_us(self, msg_id: MsgId) -> int:
        """Current interval in microseconds (-1 when not streamed)."""
        iv = self.interval_s.get(msg_id)
        return -1 if iv is None else round(iv * 1e6)

    def any_due(self, now_s: float) -> bool:
        """Whether :meth:`due` would return anything at ``now_s`` (it has no effect when it would not)."""
        return now_s + 1e-9 >= self._earliest_s

    def quiet_ticks(self, tick_index: int, tick_s: float, limit: int) -> int:
        """How many of the next ``limit`` ticks come before any stream falls due (lockstep tick folding).

        Tick ``tick_index + i`` is at ``(tick_index + i) * tick_s``, as the autopilot's clock reads it then.
        """
        n = 0
        for i in range(1, limit + 1):
            if self.any_due((tick_index + i) * tick_s):
                break
            n = i
        return n

    def due(self, now_s: float) -> list[MsgId]:
        """Messages due at ``now_s`` (sorted by id, deterministic); advances their due times."""
        eps = 1e-9
        if not self.any_due(now_s):
            return []  # most ticks: nothing due (the earliest due time is kept, not searched for)
        out = []
        next_due = self._next_due_s
        for msg_id in self._order:
            nxt = next_due[msg_id]
            if now_s + eps >= nxt:
                out.append(msg_id)
                iv = self.interval_s[msg_id]
                nxt += iv
                if nxt < now_s - iv:  # fell far behind: do not burst
                    nxt = now_s + iv
                next_due[msg_id] = nxt
        self._earliest_s = min(next_due.values(), default=math.inf)
        return out


class StreamRequests:
    """REQUEST_DATA_STREAM and the message-interval commands, on the requesting link's schedule."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.autopilot = autopilot

    def request_data_stream(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """ArduPilot's REQUEST_DATA_STREAM: a group (or ALL) at a rate; rate 0 or start_stop 0 stops it."""
        autopilot = self.autopilot
        if not addressed_to(autopilot.sysid, msg.target_system, msg.target_component):
            return []
        groups = (
            list(DATA_STREAM_GROUPS) if msg.req_stream_id == mav.MAV_DATA_STREAM_ALL else [msg.req_stream_id]
        )
        rate = msg.req_message_rate if msg.start_stop else 0
        for g in groups:
            for mid in DATA_STREAM_GROUPS.get(g, ()):
                streams.set_rate_hz(mid, rate, autopilot.t_s)
        return []

    def set_message_interval(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """MAV_CMD_SET_MESSAGE_INTERVAL: param1 id, param2 interval (us; -1 off, 0 default)."""
        autopilot = self.autopilot
        cmd = mav.MAV_CMD_SET_MESSAGE_INTERVAL
        mid = param_int(p[0], -1)
        ok = math.isfinite(p[1]) and streams.set_interval_us(mid, p[1], autopilot.t_s)
        if not ok:
            return ack(autopilot, msg, cmd, autopilot.flavour.message_interval_refusal(mid)), None
        return ack(autopilot, msg, cmd, mav.MAV_RESULT_ACCEPTED), None

    def get_message_interval(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """MAV_CMD_GET_MESSAGE_INTERVAL: ACK, then MESSAGE_INTERVAL (-1: not streamed)."""
        cmd = mav.MAV_CMD_GET_MESSAGE_INTERVAL
        mid = param_int(p[0], -1)
        if not 0 <= mid < 1 << 24:
            return ack(self.autopilot, msg, cmd, mav.MAV_RESULT_UNSUPPORTED), None
        reply = Reply(mav.MAVLink_message_interval_message(mid, streams.interval_us(mid)))
        return [*ack(self.autopilot, msg, cmd, mav.MAV_RESULT_ACCEPTED), reply], None
