"""One vehicle of a run: connect, readiness, mode, arm, take-off, judged commands, parameters, fence, hold.

A :class:`VehicleSession` holds what the runner knows of one vehicle (its link, its
:class:`~perimeter_mav.link.profiles.AutopilotProfile`, its map to the game frame) and the procedures that
bring it where a run needs it. The procedures that take time are generators: each ``yield`` is one loop
period to wait. :func:`run_together` runs any number of them side by side, one
:meth:`~perimeter_mav.runner.ticker.Ticker.step` for all, so every vehicle of a team is prepared at once in
the time of one; :func:`run_alone` runs one. Written as plain sequences, they read like the checklist a pilot
would follow: a generator for each vehicle, no threads.

The fence on the autopilot (:meth:`VehicleSession.install_fence`): the vehicle's own fence saved, the game's
uploaded, read back and compared, its parameters set (and read back) for the run; afterwards
(:meth:`VehicleSession.restore_fence`, :meth:`VehicleSession.restore_params`) what was there before goes
back, read back again. A vehicle the runner leaves alone (the autopilot flying it back from a breach) keeps
the game's fence and parameters (:meth:`VehicleSession.leave_alone`).

Judged commands. A lost ACK makes the link retry, and a real autopilot refuses some retries of a command that
did work (ArduPilot: arming an armed vehicle, a takeoff while already climbing). So a refusal or a timeout
counts as success when the vehicle shows the effect within ``JUDGE_WAIT_S`` (:meth:`VehicleSession.judged`).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Generator, Iterator, Sequence
from functools import partial
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.game.frames import norm
from perimeter_mav.link import missions
from perimeter_mav.link.errors import (
    CommandRefusedError,
    CommandTimeoutError,
    LinkError,
    LinkLostError,
)
from perimeter_mav.link.frames import GameFrameMap
from perimeter_mav.link.profiles import AutopilotProfile, UnsupportedAutopilotError, profile_for
from perimeter_mav.link.vehicle_link import Heartbeat, StatusText, VehicleLink
from perimeter_mav.mavwire import mavlink2 as M
from perimeter_mav.records import Level
from perimeter_mav.runner.autopilot_fence import AutopilotFence
from perimeter_mav.runner.mux import Stream
from perimeter_mav.runner.ticker import EventLog, Ticker

FloatArray = NDArray[np.float64]
_T = TypeVar("_T")
#: a procedure that takes time: each ``yield`` waits one loop period; its return value is the result
Procedure = Generator[None, None, _T]

HEARTBEAT_HZ = 5.0  # asked of each vehicle (best effort): a disarm or mode change is seen within 0.2 s
PROGRESS_EVERY_S = 5.0  # readiness wait: a progress line this often
PREARM_ASK_EVERY_S = 10.0  # readiness wait: MAV_CMD_RUN_PREARM_CHECKS this often (the autopilot says why)
ORIGIN_ASK_EVERY_S = 2.0  # readiness wait: the EKF origin asked for again this often
READY_HOLD_S = 1.0  # every vehicle ready this long (loop time) before arming
JUDGE_WAIT_S = 2.0  # a command whose retry was refused: how long the vehicle's state may take to show it
WARNING_SEVERITY = 4  # MAV_SEVERITY_WARNING: STATUSTEXTs this severe or worse also go to the console
ARM_RETRY_S = 15.0  # arming answered TEMPORARILY_REJECTED: asked again for this long (run time), then refused
ARM_RETRY_EVERY_S = 1.0  # ... this long after the refusal was judged (JUDGE_WAIT_S) each time
MODE_WAIT_S = 3.0  # a mode or the armed state accepted: how long its heartbeat may take (wall clock)
HOLD_WAIT_S = 2.0  # at the end: how long a vehicle may take to show its hold mode (wall clock)


class SessionError(RuntimeError):
    """A vehicle could not be brought where the run needs it (the message says which and why)."""


class VehicleSession:
    """One vehicle of a run (see the module docstring)."""

    def __init__(
        self,
        name: str,
        link: VehicleLink,
        ticker: Ticker,
        events: EventLog,
        *,
        is_air: bool | None,
        kind_hint: str = "",
        say_statustexts: bool = True,
    ) -> None:
        """``name`` prefixes its events and names it to the supervisor; ``is_air``: the vehicle the run needs.

        ``is_air=None``: any vehicle; ``kind_hint`` ends the error when it is the wrong kind (the scenario key
        that decides it); ``say_statustexts``: every STATUSTEXT of the vehicle goes into the event log.
        """
        self.name = name
        self.link = link
        self.ticker = ticker
        self.events = events
        self.is_air = is_air
        self.kind_hint = kind_hint
        self.profile_: AutopilotProfile | None = None
        self.frame: GameFrameMap | None = None  # the vehicle's local frame in the game frame (once ready)
        self._restore: list[tuple[str, float]] = []  # parameters changed for the run: (name, old value)
        self._saved_fence: list[missions.MissionItem] | None = None  # the vehicle's fence before the run
        self.left_alone = False  # the autopilot flies it (a breach): its fence and parameters stay
        self.wants_attitude = False  # ATTITUDE_QUATERNION asked for (runner.streams keeps it)
        self.stopped_streams: set[int] = set()  # the ids runner.streams asked the vehicle to stop
        ticker.supervisor.watch(name, link)
        if say_statustexts:
            link.on_statustext = self._on_statustext

    # ----------------------------------------------------------------- what it is
    @property
    def profile(self) -> AutopilotProfile:
        """How this vehicle is flown (known after :meth:`connect`)."""
        assert self.profile_ is not None, "profile known after connect()"
        return self.profile_

    def event(self, text: str, level: Level = "info") -> None:
        """An event of this vehicle (``name: text``)."""
        self.events(f"{self.name}: {text}", level)

    def _on_statustext(self, link: VehicleLink, st: StatusText) -> None:
        level: Level = st.level if st.severity <= WARNING_SEVERITY else "info"  # type: ignore[assignment]
        self.events(f"{self.name} says: {st.text}", level)

    def connect(self, timeout_s: float = 10.0) -> Heartbeat:
        """Its heartbeat and profile; :class:`SessionError` for an autopilot or vehicle kind the run cannot fly."""
        link = self.link
        hb = link.connect(timeout_s, pump=self.ticker.step if self.ticker.lockstep else None)
        try:
            self.profile_ = profile = profile_for(hb.autopilot, hb.mav_type)
        except UnsupportedAutopilotError as exc:
            raise SessionError(f"{self.name}: {exc}") from None
        if self.is_air is not None and profile.is_air != self.is_air:
            want = "an air vehicle" if self.is_air else "a ground vehicle"
            raise SessionError(
                f"{self.name}: {link.endpoint} is a {profile.key}, the scenario needs {want}{self.kind_hint}"
            )
        self.event(f"{profile.key} sysid {hb.sysid} comp {hb.compid} in {link.mode_name}")
        return hb

    def request_streams(self, position_hz: float, *, attitude: bool, origin: bool) -> None:
        """What the run needs, at the rates it needs; the rest of the default streams slowed to 2 Hz.

        Less to decode between a state's arrival and the decision on it (and, realtime, once the vehicles are
        ready, :func:`~perimeter_mav.runner.streams.trim_streams` stops the rest). ``attitude``: ATTITUDE_QUATERNION
        at 10 Hz; ``origin``: ask for the EKF origin (HOME_POSITION / GPS_GLOBAL_ORIGIN).
        """
        link, p = self.link, self.profile
        link.request_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, position_hz)
        self.wants_attitude = attitude
        if attitude:
            link.request_interval(M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 10.0)
        link.request_interval(M.MAVLINK_MSG_ID_HEARTBEAT, HEARTBEAT_HZ, required=False)
        for msg_id in (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE):
            link.request_interval(msg_id, 2.0, required=False)
        if p.ekf_status:
            link.request_interval(M.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 2.0, required=False)
        for msg_id in p.slow_streams:
            link.request_interval(msg_id, 2.0, required=False)
        if origin:
            self.request_origin()
        if not self.ticker.lockstep:
            for _ in range(3):
                link.send_timesync()

    def request_origin(self) -> None:
        """Ask for the EKF origin; not every autopilot answers both (and none before it has one): one is enough."""
        for msg_id in (M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN):
            with contextlib.suppress(LinkError):
                self.link.request_message(msg_id)

    # ----------------------------------------------------------------- where it is
    def pos_g(self) -> FloatArray:
        """Latest game-frame position."""
        assert self.frame is not None and self.link.local is not None
        return self.frame.ned_to_game(self.link.local.pos_ned_m)

    def vel_g(self) -> FloatArray | None:
        """The velocity the vehicle reports, in the game frame (None before it has reported one)."""
        local = self.link.local
        if local is None or self.frame is None:
            return None
        return self.frame.ned_vel_to_game(local.vel_ned_mps)

    def altitude_m(self) -> float:
        """Height above its local origin (0 before a position)."""
        local = self.link.local
        return -float(local.pos_ned_m[2]) if local is not None else 0.0

    def speed_mps(self) -> float:
        """The speed it reports (1 m/s before a position: not still)."""
        local = self.link.local
        return norm(local.vel_ned_mps) if local is not None else 1.0

    # ----------------------------------------------------------------- readiness
    def not_ready(self, *, need_origin: bool, need_timesync: bool) -> list[str]:
        """What keeps the vehicle from being armed, in the autopilot's words where it gives them."""
        link, p = self.link, self.profile
        missing = []
        if link.local is None:
            missing.append("no LOCAL_POSITION_NED yet")
        if need_origin and link.home is None and link.origin_geo is None:
            missing.append("no EKF origin (GPS_GLOBAL_ORIGIN / HOME_POSITION) yet")
        if p.ekf_status and not link.ekf_has_position:
            flags = "no EKF_STATUS_REPORT yet" if link.ekf_flags is None else f"flags 0x{link.ekf_flags:x}"
            missing.append(f"EKF has no absolute position yet ({flags})")
        if p.prearm_verdict(link.sys_status) is False:
            said = next((st for st in reversed(link.statustexts) if p.is_prearm_text(st.text)), None)
            missing.append(f'pre-arm checks failing: "{said.text}"' if said else "pre-arm checks failing")
        if need_timesync and not link.clock_sync.ready:
            missing.append("no TIMESYNC answer yet")
        return missing

    # ----------------------------------------------------------------- procedures
    def until(self, achieved: Callable[[], object], timeout_s: float, what: str) -> Procedure[None]:
        """Until ``achieved()`` is truthy (:meth:`VehicleLink.wait_until`'s semantics: a wall-clock deadline).

        A link that cannot work (no listener, signing mismatch) raises its typed error at once; the deadline
        passed raises :class:`LinkLostError` naming ``what``.
        """
        link = self.link
        deadline = link.clock() + timeout_s
        while True:
            link.pump()
            if achieved():
                return
            link.raise_if_unusable()
            if deadline - link.clock() <= 0:
                raise LinkLostError(f"{link.name}: no {what} within {timeout_s:.1f} s from {link.endpoint}")
            yield

    def within(self, achieved: Callable[[], bool], timeout_s: float) -> Procedure[bool]:
        """Until ``achieved()`` (True) or ``timeout_s`` of the run's time passes (False)."""
        end = self.ticker.sim_time_s + timeout_s
        while not achieved():
            if self.ticker.sim_time_s >= end:
                return False
            yield
        return True

    def judged(self, what: str, send: Callable[[], object], achieved: Callable[[], bool]) -> Procedure[None]:
        """Send a command; if it is refused or unanswered, let the vehicle's state decide (module docstring)."""
        try:
            send()
        except (CommandRefusedError, CommandTimeoutError) as exc:
            if achieved() or (yield from self.within(achieved, JUDGE_WAIT_S)):
                self.event(f"{what}: {exc}; the vehicle shows it done (its ACK was lost)", "warning")
                return
            raise

    def enter_mode(self, mode: str) -> Procedure[None]:
        """Switch mode (judged by the heartbeat), telling the supervisor first."""
        link = self.link
        supervisor = self.ticker.supervisor
        supervisor.allow_mode(self.name, mode)
        yield from self.judged(f"mode {mode}", lambda: link.send_set_mode(mode), lambda: link.in_mode(mode))
        yield from self.until(lambda: link.in_mode(mode), MODE_WAIT_S, f"heartbeat in mode {mode}")
        supervisor.expect(self.name, modes={mode})

    def arm(self) -> Procedure[None]:
        """Arm (judged by the heartbeat's armed bit); the supervisor expects it armed from then on.

        A TEMPORARILY_REJECTED answer ("retrying later should work", MAVLink's MAV_RESULT) is asked again
        for ARM_RETRY_S: PX4 answers so while its health checks settle after boot ("Arming denied: Resolve
        system health failures first", seen on PX4 SIH a few seconds after its readiness showed). Any other
        refusal, or that one past ARM_RETRY_S, ends the procedure with the autopilot's reason.
        """
        link = self.link
        give_up_s = self.ticker.sim_time_s + ARM_RETRY_S
        while True:
            try:
                yield from self.judged(
                    "arming",
                    lambda: link.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0)),
                    lambda: link.armed,
                )
                break
            except CommandRefusedError as exc:
                if exc.result != "MAV_RESULT_TEMPORARILY_REJECTED" or self.ticker.sim_time_s >= give_up_s:
                    raise
                self.event(f"arming: {exc}; asking again in {ARM_RETRY_EVERY_S:g} s", "warning")
                yield from self.within(lambda: False, ARM_RETRY_EVERY_S)
        yield from self.until(lambda: link.armed, MODE_WAIT_S, "armed heartbeat")
        self.ticker.supervisor.expect(self.name, armed=True)

    def take_off(self, altitude_m: float) -> Procedure[None]:
        """NAV_TAKEOFF (judged by the climb itself)."""
        link = self.link
        ground = self.altitude_m()

        def climbing() -> bool:
            rising = link.local is not None and float(link.local.vel_ned_mps[2]) < -0.2
            return rising or self.altitude_m() > ground + 0.3 or link.landed_state in (2, 3)

        yield from self.judged(f"takeoff to {altitude_m:g} m", lambda: link.takeoff(altitude_m), climbing)
        self.event(f"taking off to {altitude_m:g} m (no setpoint until the climb is done)")

    def prepare(
        self, hold_here: Callable[[], Stream] | None, takeoff_altitude_m: float | None
    ) -> Procedure[None]:
        """Guided mode, armed, taking off (an air vehicle whose autopilot takes off by command).

        ``hold_here`` makes the stream that holds the vehicle where it is (PX4 accepts OFFBOARD only while
        setpoints already stream, > 2 Hz: one second of them first); ``takeoff_altitude_m``: None for a
        vehicle that does not take off. The stream stays until the caller replaces it (a vehicle that takes
        off by command gets none: ArduCopter cancels a takeoff on a target before the climb is done).
        """
        p = self.profile
        streams = self.ticker.mux.streams
        if p.stream_before_guided and hold_here is not None:
            streams[self.name] = hold_here()
            for _ in range(max(int(1.0 / self.ticker.period_s), 5)):
                yield
        yield from self.enter_mode(p.guided_mode)
        yield from self.arm()
        if p.takeoff == "command" and takeoff_altitude_m is not None:
            streams.pop(self.name, None)
            yield from self.take_off(takeoff_altitude_m)
        self.event(f"armed in {self.link.mode_name}")

    # ----------------------------------------------------------------- parameters
    def set_for_run(
        self, values: dict[str, float], why: str, *, required: bool = False, only_lower: bool = False
    ) -> None:
        """Set autopilot parameters for the run, remembering the old values (:meth:`restore_params`).

        A parameter this autopilot does not have is skipped, unless ``required`` (then :class:`SessionError`,
        as for a value it does not keep); ``only_lower``: a parameter already at or below its value stays.
        """
        done = []
        olds = self.link.get_params(list(values))
        for name, value in values.items():
            old = olds[name]
            if old is None:
                if required:
                    raise SessionError(f"{self.name}: {why}: this autopilot has no parameter {name}")
                continue  # this autopilot does not have that parameter
            if only_lower and old <= value:
                continue
            try:
                kept = self.link.set_param(name, value)
            except LinkError as exc:
                if required:
                    raise SessionError(
                        f"{self.name}: {why}: {name} = {value:g} could not be set: {exc}"
                    ) from None
                continue
            self._restore.append((name, old))
            if required and not math.isclose(kept, value, rel_tol=1e-5, abs_tol=1e-5):
                raise SessionError(
                    f"{self.name}: {why}: {name} set to {value:g}, the autopilot kept {kept:g}"
                )
            done.append(f"{name}={kept:g}")
        if done:
            self.event(f"{why} ({', '.join(done)})")

    def restore_params(self) -> None:
        """Put back the parameters changed for the run, newest first, each read back (failures are logged)."""
        if self.left_alone:
            if self._restore:
                names = ", ".join(name for name, _ in self._restore)
                self.event(f"left to the autopilot: its game parameters stay ({names})", "warning")
            return
        wanted: dict[str, float] = {}
        while self._restore:
            name, old = self._restore.pop()
            try:
                self.link.set_param(name, old)
            except Exception as exc:  # restoring must not mask the outcome
                self.event(f"could not restore {name} = {old:g}: {exc}", "warning")
                continue
            wanted[name] = old
        if not wanted:
            return
        try:
            back = self.link.get_params(list(wanted))
        except Exception as exc:
            self.event(f"parameters restored; could not read them back: {exc}", "warning")
            return
        wrong = [f"{n} {back[n]} (wanted {v:g})" for n, v in wanted.items() if not _same(back[n], v)]
        if wrong:
            self.event(f"parameters restored, but the autopilot reads back {', '.join(wrong)}", "warning")
        else:
            self.event(
                f"parameters restored and read back ({', '.join(f'{n}={v:g}' for n, v in wanted.items())})"
            )

    # ----------------------------------------------------------------- the fence on the autopilot
    def fence_params(self, fence: AutopilotFence) -> dict[str, float]:
        """The parameters that enable ``fence`` on this vehicle (the ceiling counted from its home)."""
        home = self.link.home
        home_alt = fence.center.alt_m if home is None else home[2]
        return self.profile.fence_params(fence.action, round(fence.ceiling_above_m(home_alt), 2))

    def install_fence(self, fence: AutopilotFence) -> None:
        """The game's fence on the autopilot (module docstring); :class:`SessionError` if it cannot be.

        Home and the vehicle must be inside (PX4 drops a fence that does not hold home, silently but for a
        STATUSTEXT, while acknowledging it): checked here first.
        """
        link = self.link
        if self.profile.fence is None:
            return
        for what, geo in (("home", link.home), ("position", link.global_pos)):
            if geo is not None and (d := fence.distance_m(geo[0], geo[1])) >= fence.radius_m:
                raise SessionError(
                    f"{self.name}: its {what} is {d:.1f} m from the centre, outside the fence (radius "
                    f"{fence.radius_m:g} m): the autopilot would refuse or drop it"
                )
        item = fence.item()
        try:
            self._saved_fence = link.download_mission()
            link.upload_mission([item])
            back = link.download_mission()
        except missions.MissionError as exc:
            raise SessionError(str(exc)) from None
        if not missions.same_items(back, [item]):
            got = "; ".join(it.describe() for it in back) or "no items"
            raise SessionError(f"{self.name}: fence read back as {got}, uploaded {item.describe()}")
        self.set_for_run(self.fence_params(fence), f"fence on, breach action {fence.action}", required=True)
        saved = len(self._saved_fence)
        self.event(
            f"fence on the autopilot: {item.describe()}, read back equal "
            f"({saved} item{'s' if saved != 1 else ''} of its own saved)"
        )
        self.ticker.supervisor.watch_fence(self.name)

    def restore_fence(self) -> None:
        """The vehicle's own fence back (or none), read back and compared (best effort: failures are logged)."""
        saved, self._saved_fence = self._saved_fence, None
        if saved is None:
            return
        if self.left_alone:
            self.event("left to the autopilot: the game's fence stays on it", "warning")
            return
        link = self.link
        try:
            if saved:
                link.upload_mission(saved)
            else:
                link.clear_mission()
            back = link.download_mission()
        except Exception as exc:  # restoring must not mask the outcome
            self.event(f"could not restore its fence ({len(saved)} items): {exc}", "warning")
            return
        if missions.same_items(back, saved):
            self.event(f"fence restored: {len(saved)} item{'s' if len(saved) != 1 else ''}, read back equal")
        else:
            self.event(
                f"fence restored with {len(saved)} items, the autopilot reads back {len(back)}", "warning"
            )

    def leave_alone(self) -> None:
        """The autopilot flies this vehicle now (a fence breach): no hold, no restore; the supervisor lets go."""
        self.left_alone = True
        self.ticker.supervisor.release(self.name)

    # ----------------------------------------------------------------- the end
    def hold_point_ned(self) -> FloatArray | None:
        """Where to hold it: where the game frame says it is (None before a position)."""
        local = self.link.local
        if local is None:
            return None
        return local.pos_ned_m if self.frame is None else self.frame.game_to_ned(self.pos_g())

    def hold(self, timeout_s: float = HOLD_WAIT_S) -> None:
        """Into its hold mode, a zero-velocity target at its position first (best effort: errors are logged)."""
        link = self.link
        if self.profile_ is None or link.heartbeat is None:
            return
        try:
            here = self.hold_point_ned()
            if here is not None:
                link.send_local_setpoint(here, np.zeros(3))
            if link.age_s() > link.link_timeout_s:
                raise LinkLostError(f"{self.name}: link lost, hold not sent")
            mode = self.profile.hold_mode
            link.send_set_mode(mode)
            link.wait_until(
                lambda: link.in_mode(mode), timeout_s, f"mode {mode}", pump=self.ticker.pump_holding
            )
            self.event(f"holding in {link.mode_name}")
        except Exception as exc:
            self.event(f"could not switch to hold: {exc}", "warning")

    def stop_playing(self) -> None:
        """Out of the game while it goes on (an intruder captured or breached): it stops where it is.

        A zero-velocity target there, then its hold mode, without waiting for the heartbeat (the game goes
        on); the supervisor lets it go. Best effort: a failure is logged.
        """
        link = self.link
        self.ticker.supervisor.release(self.name)
        try:
            here = self.hold_point_ned()
            if here is not None:
                link.send_local_setpoint(here, np.zeros(3))
            link.send_set_mode(self.profile.hold_mode)
            self.event(f"out of the game: {self.profile.hold_mode} asked")
        except Exception as exc:
            self.event(f"could not switch to hold: {exc}", "warning")

    @property
    def link_healthy(self) -> bool:
        """Heard from within half its link timeout."""
        return self.link.age_s() <= 0.5 * self.link.link_timeout_s


def _same(value: float | None, wanted: float) -> bool:
    return value is not None and math.isclose(value, wanted, rel_tol=1e-5, abs_tol=1e-5)


def hold_all(ticker: Ticker, sessions: Sequence[VehicleSession]) -> None:
    """Hold vehicles, healthiest link first (a dead one costs its retries); the supervisor lets go first.

    A vehicle whose guided mode needs a setpoint stream (PX4 OFFBOARD) and is still in it is streamed, at its
    hold point, until its turn comes: the holds before it take a mode change and a heartbeat each, and PX4
    leaves OFFBOARD for its failsafe once setpoints stop for COM_OF_LOSS_T (1 s; seen on PX4 SIH 2 v 2 in
    realtime: the captured rover, held last, said "Failsafe activated" and began a return). In lockstep
    the holds' periods send no streams, so nothing changes there.
    """
    ticker.supervisor.release()
    streams = ticker.mux.streams
    streams.clear()
    order = sorted(sessions, key=lambda s: not s.link_healthy)
    for session in order:
        p = session.profile_
        streamed = p is not None and p.stream_before_guided and session.link.in_mode(p.guided_mode)
        here = session.hold_point_ned() if streamed else None
        if here is not None:
            streams[session.name] = partial(session.link.send_local_setpoint, here.copy(), np.zeros(3))
    for session in order:
        session.hold()
        streams.pop(session.name, None)


def wait_ready(
    ticker: Ticker,
    events: EventLog,
    sessions: Sequence[VehicleSession],
    timeout_s: float,
    *,
    need_origin: bool = True,
    need_timesync: bool = False,
) -> None:
    """Until every autopilot is ready to arm (:meth:`VehicleSession.not_ready`), saying what is missing.

    Ready means ready for READY_HOLD_S of loop time in a row: an autopilot's pre-arm verdict can pass for a
    moment while its estimator is still switching over (ArduPilot Rover, seen here). Progress every
    PROGRESS_EVERY_S; the autopilot asked to run its pre-arm checks (it says why they fail) and for its origin
    again meanwhile; :class:`SessionError` after ``timeout_s``.
    """
    t_start = ticker.sim_time_s
    next_progress = next_ask = next_origin = 0.0
    ready_since: float | None = None
    while True:
        waiting = {}
        for s in sessions:
            why = s.not_ready(need_origin=need_origin, need_timesync=need_timesync)
            if why:
                waiting[s.name] = why
        if waiting:
            ready_since = None
        elif ready_since is None:
            ready_since = ticker.sim_time_s
        if ready_since is not None and ticker.sim_time_s - ready_since >= READY_HOLD_S:
            return
        elapsed = ticker.sim_time_s - t_start
        if need_origin and elapsed >= next_origin:
            for s in sessions:
                if s.name in waiting and s.link.home is None and s.link.origin_geo is None:
                    s.request_origin()
            next_origin = elapsed + ORIGIN_ASK_EVERY_S
        if elapsed >= next_ask and elapsed > 1.0:
            for s in sessions:
                if any("pre-arm" in w for w in waiting.get(s.name, ())):
                    s.link.run_prearm_checks()
            next_ask = elapsed + PREARM_ASK_EVERY_S
        if elapsed >= next_progress and elapsed > 0.5:
            for name, why in waiting.items():
                events(f"{name}: waiting for the autopilot to be ready ({elapsed:.0f} s): {'; '.join(why)}")
            next_progress = elapsed + PROGRESS_EVERY_S
        if elapsed > timeout_s:
            raise SessionError(
                f"not ready to arm after {timeout_s:g} s: "
                + "; ".join(f"{name}: {', '.join(why)}" for name, why in waiting.items())
            )
        ticker.step()


def run_together(ticker: Ticker, procedures: Sequence[Iterator[None]]) -> None:
    """Run procedures side by side: each until it has to wait, then one step for all, until all are done."""
    live = list(procedures)
    while True:
        live = [p for p in live if _resume(p)]
        if not live:
            return
        ticker.step()


def run_alone(ticker: Ticker, procedure: Procedure[_T]) -> _T:
    """Run one procedure to its end (one step each time it waits); its result."""
    while True:
        try:
            next(procedure)
        except StopIteration as done:
            return done.value  # type: ignore[no-any-return]
        ticker.step()


def _resume(procedure: Iterator[None]) -> bool:
    """Run a procedure until it waits (True) or ends (False)."""
    try:
        next(procedure)
    except StopIteration:
        return False
    return True


__all__ = [
    "JUDGE_WAIT_S",
    "Procedure",
    "SessionError",
    "VehicleSession",
    "hold_all",
    "run_alone",
    "run_together",
    "wait_ready",
]
