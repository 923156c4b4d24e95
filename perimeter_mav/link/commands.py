"""Commands and parameters over one vehicle connection: COMMAND_LONG / COMMAND_INT, PARAM_SET / READ, modes.

Every command waits for its COMMAND_ACK with retries (the confirmation counter counts them); a refusal
raises :class:`~perimeter_mav.link.errors.CommandRefusedError` naming the command, the result and the
autopilot's reason (the STATUSTEXT that came with it); no answer raises whichever typed error explains the
silence. What differs between autopilots (mode numbers, how DO_SET_MODE carries them, the fallback for a
refused message interval) is asked of the vehicle's profile (:mod:`perimeter_mav.link.profiles`).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from perimeter_mav.link.connection import VehicleConnection
from perimeter_mav.link.errors import CommandRefusedError, CommandTimeoutError, LinkError
from perimeter_mav.link.telemetry_state import encode_param_value
from perimeter_mav.mavwire import MAV_CMD_LOCKSTEP_RESET
from perimeter_mav.mavwire import mavlink2 as M

Message = Any  # pymavlink's MAVLink_message: the library is untyped, so its fields are Any
_T = TypeVar("_T")

REASON_WAIT_S = 0.5  # after a refusal, how long to wait for the STATUSTEXT that says why
FORCE_ARM_MAGIC = 21196  # COMPONENT_ARM_DISARM param 2: arm / disarm whatever the checks say


def enum_name(enum: str, value: int) -> str:
    """The name of a MAVLink enum value (``MAV_CMD_NAV_TAKEOFF``), or ``ENUM(value)``."""
    entry = M.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum}({value})"


class CommandLink(VehicleConnection):
    """A vehicle connection that commands the vehicle and reads / writes its parameters (module docs)."""

    #: called while waiting for an answer (COMMAND_ACK, PARAM_VALUE); keeps setpoint streams alive in
    #: realtime, and must never advance a lockstep vehicle's time (commands are answered without it)
    keepalive: Callable[[], None] | None = None
    #: the clock an answer's wait is timed by (None: the link's own, the wall clock). Real firmware in
    #: lockstep answers only as its time passes (each ``keepalive`` one period): its waits go by the
    #: vehicles' time, so that a request left unanswered waits the same periods in every run
    answer_clock: Callable[[], float] | None = None

    def _wait_answer(self, timeout_s: float, done: Callable[[], _T | None]) -> _T | None:
        """Pump (and keep streams alive) until ``done()`` returns something or ``timeout_s`` passes."""
        clock = self.answer_clock or self.clock
        deadline = clock() + timeout_s
        # (on the vehicles' time: a backstop on the wall clock, should their time stand still)
        wall_deadline = self.clock() + max(10.0 * timeout_s, 10.0) if self.answer_clock else math.inf
        while True:
            value = done()
            if value is not None:
                return value
            left = deadline - clock()
            if left <= 0 or self.clock() >= wall_deadline:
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
        name = enum_name("MAV_CMD", command)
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
                raise CommandRefusedError(self.name, name, enum_name("MAV_RESULT", result), reason)
            return got
        raise self.diagnose_silence(f"{name} after {retries + 1} attempts")

    def set_param(self, name: str, value: float, *, timeout_s: float = 0.5, retries: int = 8) -> float:
        """PARAM_SET of the parameter's own type and wait for the PARAM_VALUE echo; the value it kept.

        The type is the one the vehicle reported for it (read first if unknown): PX4 refuses a REAL32 set of
        an INT32 parameter ("param types mismatch", no answer), and takes integers bytewise
        (:func:`~perimeter_mav.link.telemetry_state.encode_param_value`).
        """
        if name not in self.param_types:
            self.get_param(name)
        ptype = self.param_types.get(name, M.MAV_PARAM_TYPE_REAL32)
        bytewise = self.profile is not None and self.profile.params_bytewise
        raw = encode_param_value(value, ptype, bytewise=bytewise)
        sysid, compid = self.target
        for _ in range(retries + 1):
            self.params.pop(name, None)
            self.send(self.mav.param_set_encode(sysid, compid, name.encode(), raw, ptype))
            got = self._wait_answer(timeout_s, lambda: self.params.get(name))
            if got is not None:
                return got
        raise self.diagnose_silence(f"PARAM_SET {name} = {value}")

    def get_param(self, name: str, *, timeout_s: float = 0.5, retries: int = 4) -> float:
        """PARAM_REQUEST_READ by name (an unknown name gets no answer: CommandTimeoutError after the retries)."""
        sysid, compid = self.target
        for _ in range(retries + 1):
            self.params.pop(name, None)
            self.send(self.mav.param_request_read_encode(sysid, compid, name.encode(), -1))
            got = self._wait_answer(timeout_s, lambda: self.params.get(name))
            if got is not None:
                return got
        raise CommandTimeoutError(f"{self.name}: no PARAM_VALUE for {name} (does this autopilot have it?)")

    def get_params(
        self, names: Sequence[str], *, round_s: float = 0.5, rounds: int = 10
    ) -> dict[str, float | None]:
        """Several parameters at once: every read sent, then those unanswered again, round after round.

        A name still unanswered after ``rounds`` is None (this autopilot has no such parameter: none of the
        stacks answers a read of an unknown name). On a lossy link each read has ``rounds`` chances, and a
        missing parameter costs the rounds once, not per name.
        """
        sysid, compid = self.target
        want = list(dict.fromkeys(names))
        for name in want:
            self.params.pop(name, None)
        got: dict[str, float | None] = {}
        for _ in range(rounds):
            left = [n for n in want if n not in got]
            if not left:
                break
            for name in left:
                self.send(self.mav.param_request_read_encode(sysid, compid, name.encode(), -1))

            def answered(left: list[str] = left) -> bool | None:
                for n in left:
                    if n in self.params:
                        got[n] = self.params[n]
                return True if all(n in got for n in left) else None

            self._wait_answer(round_s, answered)
        return {n: got.get(n) for n in want}

    def request_interval(self, message_id: int, rate_hz: float, *, required: bool = True) -> None:
        """SET_MESSAGE_INTERVAL for one message (``rate_hz <= 0`` stops it).

        Refused or unanswered: an optional request (``required=False``, a rate that is merely nicer to have)
        is dropped; a required one falls back to REQUEST_DATA_STREAM for the stream group that carries the
        message where the vehicle's profile has one (ArduPilot: position, attitude), and otherwise raises.
        """
        interval_us = -1 if rate_hz <= 0 else int(1e6 / rate_hz)
        try:
            self.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, (message_id, interval_us))
        except (CommandRefusedError, CommandTimeoutError):
            if not required:
                return
            streams = None if self.profile is None else self.profile.data_streams
            stream = None if streams is None else streams.get(message_id)
            if stream is None:
                raise
            sysid, compid = self.target
            self.send(self.mav.request_data_stream_encode(sysid, compid, stream, round(rate_hz), 1))

    def request_message(self, message_id: int) -> None:
        """MAV_CMD_REQUEST_MESSAGE (the answer arrives as telemetry)."""
        self.command_long(M.MAV_CMD_REQUEST_MESSAGE, (message_id,))

    def send_set_mode(self, name: str) -> None:
        """DO_SET_MODE for mode ``name`` and wait for its ACK (not for the heartbeat)."""
        params = self.modes.set_mode_params(name)
        if params is None:
            raise self.unknown_mode(name)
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
        self.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, (1, FORCE_ARM_MAGIC if force else 0))
        self.wait_until(lambda: self.armed, timeout_s, "armed heartbeat", pump=pump)

    def disarm(self, *, force: bool = False) -> None:
        """Disarm."""
        self.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, (0, FORCE_ARM_MAGIC if force else 0))

    def takeoff(self, alt_m: float) -> None:
        """MAV_CMD_NAV_TAKEOFF to ``alt_m`` above home (ArduPilot semantics of param 7)."""
        self.command_long(M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, alt_m))

    def run_prearm_checks(self) -> None:
        """MAV_CMD_RUN_PREARM_CHECKS: the autopilot reports what fails as STATUSTEXT (best effort)."""
        with contextlib.suppress(LinkError):
            self.command_long(M.MAV_CMD_RUN_PREARM_CHECKS, (), retries=0)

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
