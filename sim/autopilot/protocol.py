"""The autopilot as seen over MAVLink: decoded messages in, message objects out. No sockets.

:class:`VehicleProtocol` is one vehicle's MAVLink side, in rooms by microservice, each a small class with
its handlers:

- ``commands.py``: COMMAND_LONG / COMMAND_INT, a table from command id to handler;
- ``lockstep.py``: the lockstep advance and reset decoded into directives for the I/O layer;
- ``param_protocol.py``: PARAM_REQUEST_LIST / _READ / PARAM_SET;
- ``missions.py``: fence items kept (missions and rally points always empty) and the FTP refusal;
- ``setpoints.py``: SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT;
- ``streams.py``: the per-link stream schedule and the requests that change it;
- ``telemetry.py``: a builder per message, from the autopilot's state;
- ``messages.py``: what they answer with (Reply, the directives, the ACK).

This module holds the table from message id to handler and the per-tick emit (``announcements``,
``due_streams``, ``drain_statustexts``), and builds the rooms. ``sim.mavlink_io`` packs and sends what it
returns. pymavlink's ``ardupilotmega`` dialect is used as a pure codec.
"""

from __future__ import annotations

from collections.abc import Callable

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.commands import Commands
from sim.autopilot.core import Autopilot
from sim.autopilot.messages import Handled, MsgId, Reply, ack, addressed_to, statustexts
from sim.autopilot.missions import Missions
from sim.autopilot.param_protocol import ParamProtocol
from sim.autopilot.setpoints import Setpoints
from sim.autopilot.streams import DEFAULT_RATES_HZ, StreamRequests, StreamSchedule
from sim.autopilot.telemetry import NEEDS_ORIGIN, Telemetry

#: a message handler: ``(msg, streams of the link it came on) -> replies`` (commands: and a directive)
MessageHandler = Callable[[mav.MAVLink_message, StreamSchedule], "list[Reply] | Handled"]


class VehicleProtocol:
    """MAVLink semantics of one simulated vehicle (component 1 of system ``autopilot.sysid``)."""

    def __init__(self, autopilot: Autopilot, origin: GeoOrigin, *, instance: int = 0, lockstep: bool = False):
        self.autopilot = autopilot
        self.origin = origin
        self.instance = instance
        self.lockstep = lockstep
        flavour = autopilot.flavour
        self.default_rates_hz = dict(DEFAULT_RATES_HZ)
        self.default_rates_hz.update(flavour.extra_stream_rates_hz)
        for msg_id in flavour.absent_streams:
            del self.default_rates_hz[msg_id]
        #: the schedule of a link made at boot (``handle``'s default link)
        self.streams = StreamSchedule(autopilot.tick_s, rates_hz=self.default_rates_hz)
        self.counters: dict[str, int] = {"ignored_target": 0, "commands": 0, "setpoints": 0}
        self.telemetry = Telemetry(autopilot, origin, instance=instance)
        self.commands = Commands(autopilot, origin, self.telemetry, self.counters, lockstep=lockstep)
        params = ParamProtocol(autopilot)
        missions = Missions(autopilot, origin)
        setpoints = Setpoints(autopilot, origin, self.counters)
        stream_requests = StreamRequests(autopilot)
        self.handlers: dict[MsgId, MessageHandler] = {
            mav.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            mav.MAVLINK_MSG_ID_TIMESYNC: self._timesync,
            mav.MAVLINK_MSG_ID_COMMAND_LONG: self.commands.command_long,
            mav.MAVLINK_MSG_ID_COMMAND_INT: self.commands.command_int,
            mav.MAVLINK_MSG_ID_SET_MODE: self._set_mode,
            mav.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: setpoints.local_ned,
            mav.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: setpoints.global_int,
            mav.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: params.request_list,
            mav.MAVLINK_MSG_ID_PARAM_REQUEST_READ: params.request_read,
            mav.MAVLINK_MSG_ID_PARAM_SET: params.set,
            mav.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: missions.request_list,
            mav.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: missions.clear_all,
            mav.MAVLINK_MSG_ID_MISSION_COUNT: missions.count,
            mav.MAVLINK_MSG_ID_MISSION_ITEM_INT: missions.item,
            mav.MAVLINK_MSG_ID_MISSION_ITEM: missions.item,
            mav.MAVLINK_MSG_ID_MISSION_REQUEST_INT: missions.request_item,
            mav.MAVLINK_MSG_ID_MISSION_REQUEST: missions.request_item,
            mav.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: missions.file_transfer,
            mav.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: stream_requests.request_data_stream,
        }

    @property
    def sysid(self) -> int:
        """The vehicle's system id."""
        return self.autopilot.sysid

    # -- messages in ------------------------------------------------------------------------------------
    def handle(self, msg: mav.MAVLink_message, streams: StreamSchedule | None = None) -> Handled:
        """Handle one decoded message; returns replies and an optional lockstep directive.

        ``streams`` is the schedule of the link the message came in on: SET_MESSAGE_INTERVAL,
        GET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM act on it only (rates are per link, as ArduPilot keeps
        them per serial port and PX4 per MAVLink instance). Default: :attr:`streams`.
        """
        handler = self.handlers.get(msg.get_msgId())
        if handler is None:
            return [], None
        result = handler(msg, self.streams if streams is None else streams)
        if isinstance(result, tuple):
            return result
        return result, None

    def _heartbeat(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """A ground station's HEARTBEAT feeds the GCS failsafe."""
        if msg.type == mav.MAV_TYPE_GCS or msg.autopilot == mav.MAV_AUTOPILOT_INVALID:
            self.autopilot.gcs_heartbeat(msg.get_srcSystem())
        return []

    def _timesync(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """TIMESYNC request (tc1 = 0): answered with sim time in ns and the request's ts1."""
        if msg.tc1 != 0:
            return []
        return [Reply(mav.MAVLink_timesync_message(round(self.autopilot.t_s * 1e9), msg.ts1))]

    def _set_mode(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """SET_MODE (the message): custom_mode as in the heartbeat, acked as the flavour does."""
        ap = self.autopilot
        if not addressed_to(ap.sysid, msg.target_system):
            return []
        if not msg.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return ack(ap, msg, ap.flavour.set_mode_ack_command, mav.MAV_RESULT_UNSUPPORTED)
        return ack(ap, msg, ap.flavour.set_mode_ack_command, ap.set_mode_custom(msg.custom_mode))

    # -- messages out -----------------------------------------------------------------------------------
    def drain_statustexts(self) -> list[mav.MAVLink_message]:
        """STATUSTEXT messages queued by the autopilot since the last call."""
        return statustexts(self.autopilot)

    def announcements(self) -> list[mav.MAVLink_message]:
        """Messages every link gets once, on events.

        HOME_POSITION and GPS_GLOBAL_ORIGIN when they are set, FENCE_STATUS at a new breach (ArduPilot).
        """
        out = []
        if self.autopilot.became_ready():
            out = [self.telemetry.home_position(), self.telemetry.gps_global_origin()]
        announce = self.autopilot.announce
        if announce:
            out.extend(m for m in map(self.telemetry.build, announce) if m is not None)
            announce.clear()
        return out

    def due_telemetry(self) -> list[mav.MAVLink_message]:
        """Stream messages due at the current sim time on the default schedule, then queued STATUSTEXTs."""
        out = self.due_streams(self.streams, {})
        out.extend(self.drain_statustexts())
        return out

    def due_streams(
        self, streams: StreamSchedule, built: dict[MsgId, mav.MAVLink_message | None]
    ) -> list[mav.MAVLink_message]:
        """Stream messages due now on one link's schedule; ``built`` caches messages across links."""
        out = []
        ready = self.autopilot.ready
        builders = self.telemetry.builders
        for mid in streams.due(self.autopilot.t_s):
            if mid in NEEDS_ORIGIN and not ready:
                continue
            if mid not in built:
                fn = builders.get(mid)
                built[mid] = None if fn is None else fn()
            m = built[mid]
            if m is not None:
                out.append(m)
        return out

    def build(self, msg_id: MsgId) -> mav.MAVLink_message | None:
        """Build the message ``msg_id`` from the current state, or None if not supported."""
        return self.telemetry.build(msg_id)
