"""Only the streams a game reads: what a vehicle pushes beyond them is stopped once it is ready (realtime).

A telemetry radio carries some 5 kB/s each way (docs/radio-link.md) and every message the runner decodes
sits between a state's arrival and the decision on it. :meth:`VehicleSession.request_streams
<perimeter_mav.runner.session.VehicleSession.request_streams>` asks for what the game reads at the rates it
needs; the autopilots push more by default (PX4's offboard link some 430 messages a second: ATTITUDE,
ALTITUDE, ESTIMATOR_STATUS, ...). Once every vehicle is ready, its preflight passed and its fence is up
(they read the vehicle's own streams), :func:`trim_streams` stops each message the vehicle has sent so
far (its :attr:`~perimeter_mav.link.telemetry_state.TelemetryState.rx_ids` census, ids the dialect does not
know included) that the game does not read, with SET_MESSAGE_INTERVAL and an
interval of -1 (MAVLink: -1 disables the message, 0 would restore its default rate); once more when they are
at their start points, for what arming and take-off started (PX4 Rover's ESC_INFO, ESC_STATUS and
SERVO_OUTPUT_RAW: 1.1 kB/s; ArduPilot's NAV_CONTROLLER_OUTPUT, POSITION_TARGET_*). The heartbeat and the
answers to requests (acks, parameters, mission items, status texts) are no streams and are never asked to
stop; a refusal is dropped (PX4 keeps some of its own). In lockstep nothing is asked: the vehicles' frames
stay as they were, bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from perimeter_mav.mavwire import mavlink2 as M

if TYPE_CHECKING:
    from perimeter_mav.runner.session import VehicleSession

#: the messages a game reads from a vehicle's streams (EKF_STATUS_REPORT: ArduPilot's readiness and health;
#: FENCE_STATUS: the autopilot's own fence)
GAME_STREAMS = frozenset(
    (
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
        M.MAVLINK_MSG_ID_SYS_STATUS,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
        M.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
        M.MAVLINK_MSG_ID_FENCE_STATUS,
    )
)
#: messages a vehicle sends that are no streams (the heartbeat, answers, events): never asked to stop
NOT_STREAMS = frozenset(
    (
        M.MAVLINK_MSG_ID_HEARTBEAT,
        M.MAVLINK_MSG_ID_COMMAND_ACK,
        M.MAVLINK_MSG_ID_COMMAND_LONG,  # PX4 commands its other components (and broadcasts some)
        M.MAVLINK_MSG_ID_PARAM_VALUE,
        M.MAVLINK_MSG_ID_STATUSTEXT,
        M.MAVLINK_MSG_ID_TIMESYNC,
        M.MAVLINK_MSG_ID_MISSION_COUNT,
        M.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        M.MAVLINK_MSG_ID_MISSION_REQUEST,
        M.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        M.MAVLINK_MSG_ID_MISSION_ACK,
        M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
        M.MAVLINK_MSG_ID_MESSAGE_INTERVAL,
        M.MAVLINK_MSG_ID_HOME_POSITION,  # asked for (REQUEST_MESSAGE); the fence and preflight read home
        M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
        M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL,
        300,  # PROTOCOL_VERSION
        410,  # EVENT (PX4's events interface)
        411,  # CURRENT_EVENT_SEQUENCE
    )
)


def streams_to_stop(session: VehicleSession) -> list[int]:
    """The ids this vehicle has pushed that the game does not read and it was not asked to stop yet."""
    need = set(GAME_STREAMS)
    if not session.wants_attitude:
        need.discard(M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION)
    return sorted(set(session.link.rx_ids) - need - NOT_STREAMS - session.stopped_streams)


def trim_streams(sessions: Sequence[VehicleSession]) -> None:
    """Stop every stream each vehicle pushes that the game does not read (realtime only: module docstring)."""
    for session in sessions:
        if session.ticker.lockstep:
            continue
        stop = streams_to_stop(session)
        for msg_id in stop:
            session.link.request_interval(msg_id, 0.0, required=False)  # interval -1: disabled
        session.stopped_streams.update(stop)
        if stop:
            names = [M.mavlink_map[i].msgname if i in M.mavlink_map else str(i) for i in stop]
            session.event(f"streams the game does not read stopped: {', '.join(names)}")


__all__ = ["GAME_STREAMS", "NOT_STREAMS", "streams_to_stop", "trim_streams"]
