"""Plays one game over two MAVLink links: connect, start procedure, cross-feedback loop, hold, result.

The same code flies the project's own ``perimeter-sim`` vehicles (realtime or lockstep), ArduPilot (Copter
defender, Rover intruder, GUIDED) and PX4 (OFFBOARD). What differs between autopilots comes from each
vehicle's :class:`~perimeter_mav.link.profiles.AutopilotProfile`; the runner never branches on the flavour.

:class:`GameRunner` composes the rooms of a run (docs/architecture.md, "The runner"):

- :class:`~perimeter_mav.runner.ticker.Ticker`: time (lockstep or realtime), the link multiplexer, the
  supervisor;
- one :class:`~perimeter_mav.runner.session.VehicleSession` per vehicle: readiness, mode, arm, take-off,
  parameters, hold;
- one :class:`~perimeter_mav.runner.actuation.Actuator` per player: fence, command form, speed trim;
- :mod:`~perimeter_mav.runner.start`: both vehicles to their start points;
- :class:`~perimeter_mav.runner.game_loop.GameLoop`: the cross-feedback loop.

Before arming: the preflight (:mod:`~perimeter_mav.runner.preflight`; a failed check ends the run with
``preflight_failed``, nothing armed) and the game's fence on both autopilots
(:meth:`~perimeter_mav.runner.session.VehicleSession.install_fence`). From arming on, the
:class:`~perimeter_mav.runner.supervision.Supervisor` watches both vehicles: an unexpected disarm or mode
change ends the game (``vehicle_disarmed`` / ``mode_changed``), a fence breach the autopilot reports
``fence_breached`` (that vehicle is left to its autopilot), the other vehicle is held, the result is written.
Ctrl-C / SIGTERM: every vehicle takes the ``on_abort`` action; a second Ctrl-C within 3 s lands them all at
once (:mod:`~perimeter_mav.runner.abort`). Every STATUSTEXT goes into the event log.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.game.breaching import warm_up
from perimeter_mav.game.frames import norm
from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.errors import LinkError, LinkLostError
from perimeter_mav.link.frames import GameFrameMap
from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.records import GameResult, TerminalRecord
from perimeter_mav.runner.abort import AbortAction, AbortSignals, LandAllNow, land_all_now, stop_all
from perimeter_mav.runner.actuation import Actuator, Fence, FenceError, OnHemisphere, OnLevel
from perimeter_mav.runner.autopilot_fence import SPEED_CAP_FACTOR, AutopilotFence
from perimeter_mav.runner.game_loop import GameLoop, Player
from perimeter_mav.runner.mux import Attachment
from perimeter_mav.runner.outcome import apply_outcome, first_order_reference
from perimeter_mav.runner.preflight import PreflightError, PreflightReport, plans_for, run_preflight
from perimeter_mav.runner.session import SessionError, VehicleSession, wait_ready
from perimeter_mav.runner.start import StartPlan, prepare_in_waves, transit
from perimeter_mav.runner.stats import LoopStats, link_summary
from perimeter_mav.runner.supervision import FENCE_BREACHED, SupervisionError
from perimeter_mav.runner.ticker import EventLog, Ticker
from perimeter_mav.scenario import Scenario
from perimeter_mav.strategy import GameParams, Observation, make_strategy
from perimeter_mav.team_scenario import team_from_scenario
from perimeter_mav.telemetry.base import NullRecorder, Recorder

FloatArray = NDArray[np.float64]

__all__ = ["Attachment", "FenceError", "GameRunner", "SessionError"]


class GameRunner:
    """One game over two links (see the module docstring)."""

    def __init__(
        self,
        scenario: Scenario,
        defender: VehicleLink,
        intruder: VehicleLink,
        *,
        lockstep: bool = False,
        recorder: Recorder | None = None,
        log: Callable[[str], None] = print,
        warn: Callable[[str], None] | None = None,
        center: tuple[float, float, float] | None = None,
        attachments: Sequence[Attachment] = (),
        preflight: bool = True,
        on_abort: AbortAction = "hold",
    ) -> None:
        """Set up both players; nothing is sent before :meth:`run`.

        ``log`` gets the event log line by line; ``warn`` (default ``log``) what must be seen even when the
        log is quiet: warnings and errors, the vehicles' STATUSTEXTs of WARNING and worse. ``attachments``
        ride along on the links (a .tlog writer, a ground-station router). ``preflight``: run the preflight
        before arming (False: skipped, and logged); ``on_abort``: what Ctrl-C / SIGTERM does to the vehicles.
        """
        s = self.scenario = scenario
        self.lockstep = lockstep
        self.recorder: Recorder = recorder or NullRecorder()
        self.center = GeoOrigin(*(center or scenario.center))
        self.ticker = ticker = Ticker(
            [defender, intruder], lockstep=lockstep, period_s=s.dt_s, attachments=attachments
        )
        self.events = EventLog(lambda: ticker.sim_time_s, recorder=self.recorder, log=log, warn=warn)
        air_intruder = s.intruder_vehicle == "quad"
        self.defender = VehicleSession("defender", defender, ticker, self.events, is_air=True)
        self.intruder = VehicleSession(
            "intruder", intruder, ticker, self.events, is_air=air_intruder, kind_hint=" ([intruder] vehicle)"
        )
        self.sessions = (self.defender, self.intruder)
        self.params = GameParams(
            R=s.R_m,
            nu=s.nu,
            dl=s.dl_m,
            dl_prime=s.dl_prime_m,
            v_D=s.defender_speed_mps,
            v_A=s.intruder_speed_mps,
            defender_step=s.defender_step,
            model=s.defender_model,
        )
        fence = Fence(s.fence_radius, s.fence_altitude)
        frame_kind = s.setpoint_frame
        self.defender_actuator = Actuator(
            self.defender, fence, OnHemisphere(s.R_m), period_s=s.dt_s, setpoint_frame=frame_kind
        )
        self.intruder_actuator = Actuator(
            self.intruder,
            fence,
            OnLevel(s.intruder_altitude_m, air_intruder),
            period_s=s.dt_s,
            setpoint_frame=frame_kind,
        )
        self.autopilot_fence = AutopilotFence(self.center, s.fence_radius, s.fence_altitude, s.fence_action)
        self.run_preflight = preflight
        self.preflight: PreflightReport | None = None
        self.on_abort: AbortAction = on_abort
        self.signals = AbortSignals(log=warn or log)
        self.stats = LoopStats()
        self.loop = GameLoop(
            s,
            ticker,
            self.events,
            Player(self.defender_actuator, make_strategy("defender", s.defender_strategy, self.params)),
            Player(self.intruder_actuator, make_strategy("intruder", s.intruder_strategy, self.params)),
            recorder=self.recorder,
            stats=self.stats,
        )

    # ----------------------------------------------------------------- phases
    def connect(self) -> None:
        """Heartbeats, profiles, telemetry rates, clocks of both vehicles."""
        self.ticker.sync()
        for session in self.sessions:
            session.connect()
        s = self.scenario
        for session in self.sessions:
            # Lockstep: positions at the loop rate, aligned with the end of each advance; realtime: faster
            # than the loop so that a fresh state is always near (as fast as the stack streams).
            rate = (
                s.loop_rate_hz
                if self.lockstep
                else min(max(2.0 * s.loop_rate_hz, 50.0), session.profile.max_stream_hz)
            )
            session.request_streams(rate, attitude=True, origin=True)

    def bring_to_start(self) -> None:
        """Ready, mapped to the game frame, armed, airborne (the defender), both still at their start points."""
        s = self.scenario
        try:
            wait_ready(self.ticker, self.events, self.sessions, s.ready_timeout_s)
        except SessionError as exc:
            if self.run_preflight:
                self.preflight_checks(not_ready=str(exc))  # what fails, in the preflight's lines
            raise
        for session in self.sessions:
            session.frame = GameFrameMap(self.center, session.link.geo_origin())
            session.event(
                f"ready; local origin at {np.round(session.frame.b, 3).tolist()} m in the game frame"
            )
        self.before_arming()
        d0, a0 = s.start_points_g_m()
        defender = StartPlan(self.defender_actuator, d0, takeoff_altitude_m=s.takeoff_altitude_m)
        intruder = StartPlan(
            self.intruder_actuator,
            a0,
            takeoff_altitude_m=s.intruder_altitude_m if self.intruder.is_air else None,
            approach_g_m=self._approach_point(d0, a0),
            horizontal=True,
        )
        prepare_in_waves(self.ticker, [[defender], [intruder]])
        transit(
            self.ticker,
            self.events,
            [defender, intruder],
            tolerance_m=s.start_tolerance_m,
            timeout_s=s.start_timeout_s,
        )

    def before_arming(self) -> None:
        """The preflight (unless skipped: logged), then the game's fence on every autopilot."""
        if self.run_preflight:
            self.preflight_checks()
        else:
            self.events("preflight skipped (--skip-preflight): arming without it", "warning")
        for session in self.sessions:
            session.install_fence(self.autopilot_fence)

    def preflight_checks(self, *, not_ready: str | None = None) -> None:
        """The preflight, every line in the event log; :class:`PreflightError` if a check failed.

        With ``not_ready`` (the vehicles never became ready to arm) it fails whatever the checks say; they
        say what fails.
        """
        sessions = {session.name: session for session in self.sessions}
        plans, run = plans_for(team_from_scenario(self.scenario), sessions, self.autopilot_fence)
        report = run_preflight(self.ticker, plans, run)
        self.preflight = report
        for check in report.checks:
            self.events(f"preflight: {check.line()}", "warning" if check.status == "fail" else "info")
        self.events(report.lines()[-1], "info" if report.ok else "error")
        if not report.ok or not_ready:
            fails = "; ".join(f"{c.vehicle} {c.name}: {c.value} ({c.limit})" for c in report.failures)
            raise PreflightError(
                ", ".join(w for w in (not_ready, f"preflight failed, nothing armed: {fails}") if w)
            )

    def _approach_point(self, d0: FloatArray, a0: FloatArray) -> FloatArray | None:
        """Where a ground intruder lines up (profiles with ``line_up``): ``approach_m`` behind its start point.

        Behind along its first move: what the intruder's strategy decides at the start configuration (asked
        of a fresh instance, so the game's strategy keeps no trace of it). None: no approach (air intruder,
        a profile without ``line_up``, or ``[intruder] approach_m = 0``).
        """
        s = self.scenario
        if self.intruder.is_air or s.approach_m <= 0 or not self.intruder.profile.line_up:
            return None
        probe = make_strategy("intruder", s.intruder_strategy, self.params)
        cmd = probe.decide(Observation(0.0, d0, np.array([a0[0], a0[1], 0.0])))
        u = np.array([cmd.vel_g_mps[0], cmd.vel_g_mps[1], 0.0])
        length = norm(u)
        if length < 1e-9:
            return None
        out: FloatArray = a0 - s.approach_m * u / length
        return out

    def apply_speed_limits(self) -> None:
        """Cap each vehicle's speed parameters for the game, remembering the old values.

        Carrot mode with ``limit_speed``: at its player's speed (the carrot is flown at the autopilot's
        speed). Otherwise lowered to SPEED_CAP_FACTOR times it where they are higher: what someone else's
        setpoint can make it fly, and so how far past the fence it goes before the autopilot's action.
        """
        s = self.scenario
        exact = s.command_mode == "carrot" and s.limit_speed
        for session, speed in ((self.defender, s.defender_speed_mps), (self.intruder, s.intruder_speed_mps)):
            if exact:
                session.set_for_run(
                    session.profile.speed_limits(speed), f"speed limited to {speed:g} m/s for the game"
                )
            else:
                cap = SPEED_CAP_FACTOR * speed
                session.set_for_run(
                    session.profile.speed_limits(cap),
                    f"speed capped at {cap:g} m/s for the game",
                    only_lower=True,
                )

    def apply_gcs_failsafe(self) -> None:
        """Arm each autopilot's own link-loss failsafe for the game (``[control] gcs_failsafe``)."""
        choice = self.scenario.gcs_failsafe
        if choice == "off":
            return
        for session in self.sessions:
            values = session.profile.gcs_failsafe_params.get(choice, {})
            session.set_for_run(
                values, f"own failsafe armed for the game: {choice} if the runner goes silent"
            )

    # ----------------------------------------------------------------- everything
    def run(self) -> GameResult:
        """Connect, start, play, hold; always returns a result (with ``error`` if it did not finish)."""
        terminal: tuple[TerminalRecord, TerminalRecord | None] | None = None
        failure: tuple[str, str] | None = None  # (terminal_event, error)
        hold = list(self.sessions)
        action: AbortAction = "hold"
        warm_up()  # compile / load the solver kernels now: never inside the start procedure or the game
        with self.signals:
            try:
                self.connect()
                self.bring_to_start()
                self.apply_speed_limits()
                self.apply_gcs_failsafe()
                terminal = self.loop.play()
            except KeyboardInterrupt:
                action = self.on_abort
                why = "Ctrl-C" if self.signals.signal_name in (None, "SIGINT") else self.signals.signal_name
                failure = ("interrupted", f"interrupted ({why}): every vehicle to {action}")
                self.events(failure[1], "warning")
            except SupervisionError as exc:
                # the vehicle that misbehaved is left alone (a pilot or its own fence action has it)
                failure = (exc.event, str(exc))
                hold = [session for session in self.sessions if session.name != exc.role]
                if exc.event == FENCE_BREACHED:
                    next(s for s in self.sessions if s.name == exc.role).leave_alone()
                self.events(str(exc), "error")
            except PreflightError as exc:
                failure = ("preflight_failed", str(exc))
                self.events(str(exc), "error")
            except (LinkError, FenceError, SessionError) as exc:
                failure = ("link_lost" if isinstance(exc, LinkLostError) else "aborted", str(exc))
                self.events(str(exc), "error")
            finally:
                self._wind_down(hold, action)
        return self._result(terminal, failure)

    def _wind_down(self, stop: list[VehicleSession], action: AbortAction) -> None:
        """Stop the vehicles (hold, or the abort action), restore their parameters and fences, flush.

        A second Ctrl-C within 3 s lands every vehicle at once instead (:mod:`~perimeter_mav.runner.abort`).
        """
        if not self.stats.wall_end_s:
            self.stats.wall_end_s = time.monotonic()
        self.signals.begin()
        with contextlib.suppress(KeyboardInterrupt):
            try:
                stop_all(self.ticker, stop, action)
                for session in self.sessions:
                    session.restore_params()
                    session.restore_fence()
            except LandAllNow:
                self.events("second Ctrl-C: landing every vehicle at once", "warning")
                land_all_now(self.ticker, [s for s in self.sessions if not s.left_alone])
            self.ticker.mux.flush_attachments()
        self.stats.lockstep_repeats = self.ticker.timebase.repeats

    def _result(
        self, terminal: tuple[TerminalRecord, TerminalRecord | None] | None, failure: tuple[str, str] | None
    ) -> GameResult:
        s = self.scenario
        result = GameResult(
            R_m=s.R_m,
            terminal_event="aborted",
            first_order=first_order_reference(s),
            scenario=s.to_json(),
            lockstep=self.lockstep,
            loop=self.stats.summary(),
            events=self.events.events,
            links={session.name: link_summary(session.link, self.stats) for session in self.sessions},
            preflight=None if self.preflight is None else self.preflight.to_json(),
        )
        if terminal is not None:
            apply_outcome(result, s, *terminal)
        if failure is not None:  # interrupted / link lost / aborted: keep the reason
            result.terminal_event, result.error = failure
        return result
