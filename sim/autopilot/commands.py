"""COMMAND_LONG and COMMAND_INT: one table from command id to handler, as ArduPilot's and PX4's handlers are.

Every command addressed to this vehicle gets exactly one COMMAND_ACK (UNSUPPORTED for one the table does
not hold). :class:`Commands` holds the table; the flight commands (arming, modes, takeoff, land, return,
reposition, speed, fence) are its own small methods calling :class:`~sim.autopilot.core.Autopilot`, the
others are the rooms' (lockstep advance: ``lockstep.py``; message intervals: ``streams.py``).

A handler is ``(msg, params, frame, streams) -> (replies, directive)``: ``params`` are the seven parameters
as floats (COMMAND_INT's x, y as their integers, z as given), ``frame`` is COMMAND_INT's frame (None for
COMMAND_LONG), ``streams`` the schedule of the link the command came in on.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.mavwire import MAV_ARM_FORCE_MAGIC, MAV_CMD_LOCKSTEP_ADVANCE, MAV_CMD_LOCKSTEP_RESET
from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.core import Autopilot
from sim.autopilot.flavour import Outcome, param_int
from sim.autopilot.lockstep import LockstepCommands
from sim.autopilot.messages import Handled, Reply, ack, addressed_to
from sim.autopilot.params import ParamError
from sim.autopilot.streams import StreamRequests
from sim.autopilot.telemetry import NEEDS_ORIGIN, Telemetry

if TYPE_CHECKING:
    from sim.autopilot.streams import StreamSchedule

CommandHandler = Callable[[mav.MAVLink_message, tuple[float, ...], "int | None", "StreamSchedule"], Handled]


class Commands:
    """The command table of one vehicle (``table``: command id -> handler); counts ``commands``."""

    def __init__(
        self,
        autopilot: Autopilot,
        origin: GeoOrigin,
        telemetry: Telemetry,
        counters: dict[str, int],
        *,
        lockstep: bool,
    ) -> None:
        self.autopilot = autopilot
        self.origin = origin
        self.telemetry = telemetry
        self.counters = counters
        self.lockstep = LockstepCommands(autopilot, lockstep=lockstep)
        streams = StreamRequests(autopilot)
        self.table: dict[int, CommandHandler] = {
            MAV_CMD_LOCKSTEP_ADVANCE: self.lockstep.advance,
            mav.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            mav.MAV_CMD_DO_SET_MODE: self._set_mode,
            mav.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            mav.MAV_CMD_NAV_LAND: self._land,
            mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._return_to_launch,
            mav.MAV_CMD_DO_REPOSITION: self._reposition,
            mav.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
            mav.MAV_CMD_DO_FENCE_ENABLE: self._fence_enable,
            mav.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            mav.MAV_CMD_RUN_PREARM_CHECKS: self._run_prearm_checks,
            mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._autopilot_capabilities,
            mav.MAV_CMD_GET_HOME_POSITION: self._get_home_position,
            mav.MAV_CMD_SET_MESSAGE_INTERVAL: streams.set_message_interval,
            mav.MAV_CMD_GET_MESSAGE_INTERVAL: streams.get_message_interval,
            mav.MAV_CMD_INJECT_FAILURE: self._inject_failure,
        }

    # -- the two messages ---------------------------------------------------------------------------------
    def command_long(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> Handled:
        """COMMAND_LONG: the seven parameters as floats."""
        if not addressed_to(self.autopilot.sysid, msg.target_system, msg.target_component):
            return [], None
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        return self._run(msg, msg.command, p, None, streams)

    def command_int(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> Handled:
        """COMMAND_INT: x, y as their integers, z as given; the lockstep reset reads them as its home."""
        if not addressed_to(self.autopilot.sysid, msg.target_system, msg.target_component):
            return [], None
        if msg.command == MAV_CMD_LOCKSTEP_RESET:
            return self.lockstep.reset(msg)
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        return self._run(msg, msg.command, p, msg.frame, streams)

    def _run(
        self,
        msg: mav.MAVLink_message,
        cmd: int,
        p: tuple[float, ...],
        frame: int | None,
        streams: StreamSchedule,
    ) -> Handled:
        self.counters["commands"] += 1
        handler = self.table.get(cmd)
        if handler is None:
            return ack(self.autopilot, msg, cmd, mav.MAV_RESULT_UNSUPPORTED), None
        return handler(msg, p, frame, streams)

    # -- flight commands ----------------------------------------------------------------------------------
    def _arm_disarm(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """param1 1 arm / 0 disarm; param2 = the force magic skips the checks."""
        ap = self.autopilot
        force = param_int(p[1]) == MAV_ARM_FORCE_MAGIC
        out = ap.arm(force) if p[0] >= 0.5 else ap.disarm(force)
        return ack(ap, msg, mav.MAV_CMD_COMPONENT_ARM_DISARM, out), None

    def _set_mode(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """DO_SET_MODE as the flavour numbers it (``Flavour.decode_do_set_mode``)."""
        ap = self.autopilot
        cmd = mav.MAV_CMD_DO_SET_MODE
        custom = ap.flavour.decode_do_set_mode(p[0], p[1], p[2])
        if custom is None:
            return ack(ap, msg, cmd, mav.MAV_RESULT_UNSUPPORTED), None
        return ack(ap, msg, cmd, ap.set_mode_custom(custom)), None

    def _takeoff(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """NAV_TAKEOFF: param7 the altitude (above home; AMSL on PX4 and in a global frame)."""
        ap = self.autopilot
        alt = p[6]
        amsl = ap.flavour.takeoff_alt_is_amsl or frame in (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT)
        if math.isfinite(alt) and amsl:
            alt = alt - self.origin.alt_m
        out = ap.takeoff(alt if math.isfinite(alt) else None)
        return ack(ap, msg, mav.MAV_CMD_NAV_TAKEOFF, out), None

    def _land(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """NAV_LAND: the LAND mode."""
        return ack(self.autopilot, msg, mav.MAV_CMD_NAV_LAND, self.autopilot.land()), None

    def _return_to_launch(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """NAV_RETURN_TO_LAUNCH: the RTL mode."""
        out = self.autopilot.return_to_launch()
        return ack(self.autopilot, msg, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, out), None

    def _reposition(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """DO_REPOSITION to a global position (COMMAND_LONG: degrees, AMSL; COMMAND_INT: 1e7 deg, frame)."""
        if frame is None:  # COMMAND_LONG: degrees as floats, altitude AMSL (as PX4 reads it)
            lat, lon, alt, frame = p[4], p[5], p[6], mav.MAV_FRAME_GLOBAL
        else:
            lat, lon, alt = p[4] * 1e-7, p[5] * 1e-7, p[6]
        ap = self.autopilot
        here_lat, here_lon, here_alt = self.origin.from_ned(ap.state.pos_ned_m)
        if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0 and lon == 0):
            lat, lon = here_lat, here_lon
        if not math.isfinite(alt):
            alt = here_alt
        elif frame not in (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT):
            alt += self.origin.alt_m  # relative / terrain (flat at home altitude)
        if abs(lat) > 90 or abs(lon) > 180:
            out = Outcome(mav.MAV_RESULT_FAILED, "Reposition: invalid latitude/longitude")
        else:
            pos = self.origin.to_ned(lat, lon, alt)
            if ap.kind == "rover":
                pos[2] = 0.0
            change_mode = bool(param_int(p[1]) & mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
            out = ap.reposition(pos, change_mode)
        return ack(ap, msg, mav.MAV_CMD_DO_REPOSITION, out), None

    def _change_speed(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """DO_CHANGE_SPEED: param2 m/s into the flavour's speed parameter (``Flavour.speed_param``)."""
        ap = self.autopilot
        speed_mps = p[1]
        if not math.isfinite(speed_mps) or speed_mps <= 0:
            out = Outcome(mav.MAV_RESULT_FAILED)
        else:
            name, scale = ap.flavour.speed_param()
            try:
                ap.set_param(name, speed_mps * scale)
            except ParamError as exc:
                out = Outcome(mav.MAV_RESULT_FAILED, str(exc))
            else:
                out = Outcome(mav.MAV_RESULT_ACCEPTED)
        return ack(ap, msg, mav.MAV_CMD_DO_CHANGE_SPEED, out), None

    def _fence_enable(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """DO_FENCE_ENABLE: param1 1 on / 0 off, into the flavour's parameter (UNSUPPORTED without one)."""
        ap = self.autopilot
        cmd = mav.MAV_CMD_DO_FENCE_ENABLE
        name = ap.flavour.fence_enable_param
        if name is None:
            return ack(ap, msg, cmd, mav.MAV_RESULT_UNSUPPORTED), None
        ap.set_param(name, 1 if p[0] >= 0.5 else 0)
        return ack(ap, msg, cmd, mav.MAV_RESULT_ACCEPTED), None

    def _inject_failure(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """INJECT_FAILURE (PX4, with SYS_FAILURE_EN): the battery OFF reads empty (3.6 V a cell, 0 %), OK again."""
        ap = self.autopilot
        cmd = mav.MAV_CMD_INJECT_FAILURE
        if not ap.flavour.failure_injection:
            return ack(ap, msg, cmd, mav.MAV_RESULT_UNSUPPORTED), None
        if ap.params.get("SYS_FAILURE_EN") < 1:
            return ack(ap, msg, cmd, Outcome(mav.MAV_RESULT_DENIED, "Failure injection disabled")), None
        unit, kind = param_int(p[0], -1), param_int(p[1], -1)
        if unit != mav.FAILURE_UNIT_SYSTEM_BATTERY or kind not in (mav.FAILURE_TYPE_OK, mav.FAILURE_TYPE_OFF):
            return ack(ap, msg, cmd, mav.MAV_RESULT_UNSUPPORTED), None
        ap.battery_failed = kind == mav.FAILURE_TYPE_OFF
        if ap.battery_failed:
            ap.say("Low battery\t", mav.MAV_SEVERITY_WARNING)
        return ack(ap, msg, cmd, mav.MAV_RESULT_ACCEPTED), None

    def _run_prearm_checks(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """RUN_PREARM_CHECKS: a failing check said at once."""
        out = self.autopilot.run_prearm_checks()
        return ack(self.autopilot, msg, mav.MAV_CMD_RUN_PREARM_CHECKS, out), None

    # -- requests for a message ---------------------------------------------------------------------------
    def _request_message(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """REQUEST_MESSAGE: param1 the id; ACK, then the message (UNSUPPORTED: no builder for it)."""
        ap = self.autopilot
        cmd = mav.MAV_CMD_REQUEST_MESSAGE
        want = param_int(p[0], -1)
        if want in NEEDS_ORIGIN and not ap.ready:
            # as ArduPilot: accepted, but there is nothing to send before home / the EKF origin is set
            return ack(ap, msg, cmd, mav.MAV_RESULT_ACCEPTED), None
        m = self.telemetry.build(want)
        if m is None:
            return ack(ap, msg, cmd, mav.MAV_RESULT_UNSUPPORTED), None
        return [*ack(ap, msg, cmd, mav.MAV_RESULT_ACCEPTED), Reply(m)], None

    def _autopilot_capabilities(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """REQUEST_AUTOPILOT_CAPABILITIES: ACK, then AUTOPILOT_VERSION."""
        cmd = mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
        replies = ack(self.autopilot, msg, cmd, mav.MAV_RESULT_ACCEPTED)
        return [*replies, Reply(self.telemetry.autopilot_version())], None

    def _get_home_position(
        self, msg: mav.MAVLink_message, p: tuple[float, ...], frame: int | None, streams: StreamSchedule
    ) -> Handled:
        """GET_HOME_POSITION: ACK, then HOME_POSITION (nothing before the estimator has set home)."""
        ap = self.autopilot
        cmd = mav.MAV_CMD_GET_HOME_POSITION
        if not ap.ready:
            return ack(ap, msg, cmd, mav.MAV_RESULT_ACCEPTED), None
        return [*ack(ap, msg, cmd, mav.MAV_RESULT_ACCEPTED), Reply(self.telemetry.home_position())], None
