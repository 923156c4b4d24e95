"""Plays one game of any team scenario over MAVLink: N defenders against M intruders, one vehicle each.

The same code flies the project's own ``perimeter-sim`` vehicles (realtime or lockstep, one vehicle per
process or many: ``--count K``), ArduPilot (Copter defenders, Rover intruders, GUIDED) and PX4 (OFFBOARD);
one defender against one intruder is the special case it plays as the paper's game, bit for bit
(:class:`~perimeter_mav.runner.game_runner.GameRunner` is that case). The rooms it composes
(docs/architecture.md, "The runner"):

- :class:`~perimeter_mav.runner.ticker.Ticker`: time, the link multiplexer, the supervisor;
- one :class:`~perimeter_mav.runner.session.VehicleSession` and one
  :class:`~perimeter_mav.runner.actuation.Actuator` per player;
- :mod:`~perimeter_mav.runner.start`: every vehicle prepared in waves (the defenders side by side, then the
  intruders side by side) and flown to its start point; the game starts when every one is there;
- :class:`~perimeter_mav.runner.team_loop.TeamGameLoop`: the loop.

Before arming: the preflight (:mod:`~perimeter_mav.runner.preflight`; a failed check ends the run with
``preflight_failed``, nothing armed) and the game's fence on every autopilot
(:meth:`~perimeter_mav.runner.session.VehicleSession.install_fence`). Ctrl-C / SIGTERM: every vehicle takes
the ``on_abort`` action; a second Ctrl-C within 3 s lands them all at once (:mod:`~perimeter_mav.runner.abort`).

Supervision for a team: a vehicle that is lost, disarms or is taken over leaves the game (its pairs are
re-assigned, the event log says so) unless the scenario says ``[team] on_vehicle_lost = "abort"``; in a
one-vs-one game it ends the game, as it always did. A fence breach the autopilot reports ends the game
(``fence_breached``): that vehicle is left to its autopilot's fence action, every other one held. At the end every vehicle still in the runner's hands is
held, the parameters changed for the game are restored, and the result is written whatever happened.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.game.breaching import warm_up
from perimeter_mav.game.frames import norm
from perimeter_mav.game.payoff import most_threatening, pair_payoffs
from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.errors import LinkError, LinkLostError
from perimeter_mav.link.frames import GameFrameMap
from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.records import TeamResult
from perimeter_mav.runner.abort import (
    SECOND_PRESS_S,
    AbortAction,
    AbortSignals,
    LandAllNow,
    land_all_now,
    stop_all,
)
from perimeter_mav.runner.actuation import Actuator, Fence, FenceError, OnHemisphere, OnLevel
from perimeter_mav.runner.autopilot_fence import SPEED_CAP_FACTOR, AutopilotFence
from perimeter_mav.runner.mux import Attachment
from perimeter_mav.runner.preflight import PreflightError, PreflightReport, plans_for, run_preflight
from perimeter_mav.runner.separation import SeparationRule
from perimeter_mav.runner.session import SessionError, VehicleSession, wait_ready
from perimeter_mav.runner.start import StartPlan, prepare_in_waves, transit
from perimeter_mav.runner.stats import LoopStats, link_summary
from perimeter_mav.runner.streams import trim_streams
from perimeter_mav.runner.supervision import FENCE_BREACHED, SupervisionError
from perimeter_mav.runner.team_loop import TeamGameLoop, TeamOutcome, TeamPlayer
from perimeter_mav.runner.team_results import last_positions, team_result
from perimeter_mav.runner.ticker import EventLog, Ticker
from perimeter_mav.runner.timebase import TimebaseFactory
from perimeter_mav.strategy import Observation, make_strategy
from perimeter_mav.team_scenario import PlayerSpec, TeamScenario
from perimeter_mav.telemetry.base import Recorder, TeamRecorderProtocol

FloatArray = NDArray[np.float64]


class _Events:
    """The recorders' side of the event log (both the one-vs-one and the team view take events)."""

    def __init__(self, recorder: Recorder | None, team_recorder: TeamRecorderProtocol | None) -> None:
        self.sinks = [r for r in (recorder, team_recorder) if r is not None]

    def event(self, t_s: float, text: str, level: str = "info") -> None:
        """To every recorder."""
        for sink in self.sinks:
            sink.event(t_s, text, level)


#: a team game's defenders fly no lower than this fraction of the base tolerance (OnHemisphere.floor_m)
FLOOR_OF_BASE_TOLERANCE = 0.6


class TeamRunner:
    """One game of a team scenario on one vehicle per player (see the module docstring)."""

    def __init__(
        self,
        ts: TeamScenario,
        links: Mapping[str, VehicleLink],
        *,
        lockstep: bool = False,
        recorder: Recorder | None = None,
        team_recorder: TeamRecorderProtocol | None = None,
        log: Callable[[str], None] = print,
        warn: Callable[[str], None] | None = None,
        center: tuple[float, float, float] | None = None,
        attachments: Sequence[Attachment] = (),
        separation: SeparationRule | None = None,
        on_vehicle_lost: str | None = None,
        timebase: TimebaseFactory | None = None,
        preflight: bool = True,
        on_abort: AbortAction = "hold",
    ) -> None:
        """Set up every player; nothing is sent before :meth:`run`.

        ``links``: every player's vehicle link by the player's name. ``recorder``: the one-vs-one view (a
        1 v 1 game's ticks); ``team_recorder``: the team view (every game's ticks). ``log`` / ``warn``: the
        event log's lines (``warn`` gets warnings and worse). ``timebase`` (optional) makes the run's
        timebase (real firmware on perimeter-sim's physics: ``FirmwareLockstepTimebase``). ``preflight``:
        run the preflight before arming (False: skipped, and logged); ``on_abort``: what Ctrl-C / SIGTERM
        does to the vehicles.
        """
        missing = [p.name for p in ts.players if p.name not in links]
        if missing:
            raise SessionError(
                f"no vehicle for player {', '.join(missing)} (give each player's --vehicle NAME=URL)"
            )
        s = ts.base
        self.ts = ts
        self.center = GeoOrigin(*(center or s.center))
        self.ticker = ticker = Ticker(
            [links[p.name] for p in ts.players],
            lockstep=lockstep,
            period_s=s.dt_s,
            attachments=attachments,
            timebase=timebase,
        )
        self.lockstep = ticker.lockstep
        self.events = EventLog(
            lambda: ticker.sim_time_s, recorder=_Events(recorder, team_recorder), log=log, warn=warn
        )
        self.team_recorder = team_recorder
        fence = Fence(s.fence_radius, s.fence_altitude)
        self.defenders = [
            self._player(spec, i, links[spec.name], fence) for i, spec in enumerate(ts.defenders)
        ]
        self.intruders = [
            self._player(spec, k, links[spec.name], fence) for k, spec in enumerate(ts.intruders)
        ]
        self.players = self.defenders + self.intruders
        self.sessions = [p.session for p in self.players]
        self.autopilot_fence = AutopilotFence(self.center, s.fence_radius, s.fence_altitude, s.fence_action)
        self.run_preflight = preflight
        self.preflight: PreflightReport | None = None
        self.on_abort: AbortAction = on_abort
        self.signals = AbortSignals(log=warn or log)
        self._silent: set[str] = set()  # vehicles whose link was lost (nothing restored on them)
        self.stats = LoopStats()
        self.loop = TeamGameLoop(
            ts,
            ticker,
            self.events,
            self.defenders,
            self.intruders,
            stats=self.stats,
            recorder=recorder,
            team_recorder=team_recorder,
            separation=separation
            or (SeparationRule(min_distance_m=s.separation_m) if s.separation_m > 0 else None),
            on_vehicle_lost=on_vehicle_lost or s.on_vehicle_lost,
        )

    def _player(self, spec: PlayerSpec, index: int, link: VehicleLink, fence: Fence) -> TeamPlayer:
        s = self.ts.base
        air = spec.role == "defender" or spec.vehicle == "quad"
        hint = (
            ""
            if spec.role == "defender"
            else " ([intruder] vehicle)"
            if self.ts.one_vs_one
            else " (its vehicle)"
        )
        session = VehicleSession(spec.name, link, self.ticker, self.events, is_air=air, kind_hint=hint)
        # a defender that plays on after a capture (more than one intruder) keeps a floor above the ground
        floor = FLOOR_OF_BASE_TOLERANCE * s.base_tolerance_m if len(self.ts.intruders) > 1 else 0.0
        surface = (
            OnHemisphere(s.R_m, floor) if spec.role == "defender" else OnLevel(s.intruder_altitude_m, air)
        )
        actuator = Actuator(session, fence, surface, period_s=s.dt_s, setpoint_frame=s.setpoint_frame)
        return TeamPlayer(spec, index, actuator)

    # ----------------------------------------------------------------- phases
    def connect(self) -> None:
        """Heartbeats, profiles, telemetry rates, clocks of every vehicle."""
        self.ticker.sync()
        for session in self.sessions:
            session.connect()
        s = self.ts.base
        for session in self.sessions:
            # Lockstep: positions at the loop rate, aligned with the end of each advance; realtime: faster
            # than the loop so that a fresh state is always near (as fast as the stack streams).
            rate = (
                s.loop_rate_hz
                if self.ticker.timebase.streams_aligned
                else min(max(2.0 * s.loop_rate_hz, 50.0), session.profile.max_stream_hz)
            )
            session.request_streams(rate, attitude=True, origin=True)

    def bring_to_start(self) -> None:
        """Ready, mapped to the game frame, armed, airborne (air vehicles), all still at their start points."""
        s = self.ts.base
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
        trim_streams(self.sessions)  # after the preflight and the fence: they see the vehicle's own streams
        approach = self._approach_points()
        defenders = [
            StartPlan(p.actuator, np.array(p.spec.start_g_m), takeoff_altitude_m=s.takeoff_altitude_m)
            for p in self.defenders
        ]
        intruders = [
            StartPlan(
                p.actuator,
                self._intruder_start(p),
                takeoff_altitude_m=s.intruder_altitude_m if p.session.is_air else None,
                approach_g_m=approach[k],
                horizontal=True,
            )
            for k, p in enumerate(self.intruders)
        ]
        prepare_in_waves(self.ticker, [defenders, intruders])
        transit(
            self.ticker,
            self.events,
            defenders + intruders,
            tolerance_m=s.start_tolerance_m,
            timeout_s=s.start_timeout_s,
        )
        trim_streams(self.sessions)  # what arming and take-off started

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
        plans, run = plans_for(self.ts, {s.name: s for s in self.sessions}, self.autopilot_fence)
        report = self.preflight = run_preflight(self.ticker, plans, run)
        for check in report.checks:
            self.events(f"preflight: {check.line()}", "warning" if check.status == "fail" else "info")
        self.events(report.lines()[-1], "info" if report.ok else "error")
        if not report.ok or not_ready:
            fails = "; ".join(f"{c.vehicle} {c.name}: {c.value} ({c.limit})" for c in report.failures)
            raise PreflightError(
                ", ".join(w for w in (not_ready, f"preflight failed, nothing armed: {fails}") if w)
            )

    def _intruder_start(self, p: TeamPlayer) -> FloatArray:
        a0 = np.array(p.spec.start_g_m, dtype=float)
        if p.session.is_air:
            a0[2] = self.ts.base.intruder_altitude_m
        return a0

    def _approach_points(self) -> list[FloatArray | None]:
        """Where each ground intruder lines up (profiles with ``line_up``): ``approach_m`` behind its start.

        Behind along its first move: what its strategy decides at the start configuration against its first
        opponent (asked of a fresh instance, so the game's strategy keeps no trace of it). None: no approach
        (an air intruder, a profile without ``line_up``, or ``[intruder] approach_m = 0``).
        """
        s = self.ts.base
        D = np.array([p.spec.start_g_m for p in self.defenders])
        A = np.array([[p.spec.start_g_m[0], p.spec.start_g_m[1], 0.0] for p in self.intruders])
        if self.loop.duel:
            opponent: tuple[int | None, ...] = (0,)
        else:
            pay = pair_payoffs(D, A, self.loop.v_defender, self.loop.v_intruder, s.R_m, nu=self.ts.nu)
            opponent = most_threatening(pay)
        out: list[FloatArray | None] = []
        for k, p in enumerate(self.intruders):
            j = opponent[k]
            if p.session.is_air or s.approach_m <= 0 or not p.session.profile.line_up or j is None:
                out.append(None)
                continue
            probe = make_strategy("intruder", p.spec.strategy, self.loop.params(j, k))
            cmd = probe.decide(Observation(0.0, D[j], A[k]))
            u = np.array([cmd.vel_g_mps[0], cmd.vel_g_mps[1], 0.0])
            length = norm(u)
            out.append(None if length < 1e-9 else A[k] - s.approach_m * u / length)
        return out

    def apply_speed_limits(self) -> None:
        """Cap each vehicle's speed parameters for the game, remembering the old values.

        Carrot mode with ``limit_speed``: at its player's speed (the carrot is flown at the autopilot's
        speed). Otherwise lowered to SPEED_CAP_FACTOR times it where they are higher: what someone else's
        setpoint can make it fly, and so how far past the fence it goes before the autopilot's action.
        """
        s = self.ts.base
        exact = s.command_mode == "carrot" and s.limit_speed
        for p in self.players:
            speed = p.spec.speed_mps
            if exact:
                p.session.set_for_run(
                    p.session.profile.speed_limits(speed), f"speed limited to {speed:g} m/s for the game"
                )
            else:
                cap = SPEED_CAP_FACTOR * speed
                p.session.set_for_run(
                    p.session.profile.speed_limits(cap),
                    f"speed capped at {cap:g} m/s for the game",
                    only_lower=True,
                )

    def apply_gcs_failsafe(self) -> None:
        """Arm each autopilot's own link-loss failsafe for the game (``[control] gcs_failsafe``)."""
        choice = self.ts.base.gcs_failsafe
        if choice == "off":
            return
        for session in self.sessions:
            values = session.profile.gcs_failsafe_params.get(choice, {})
            session.set_for_run(
                values, f"own failsafe armed for the game: {choice} if the runner goes silent"
            )

    # ----------------------------------------------------------------- everything
    def play(self) -> TeamResult:
        """:meth:`run`, and the game's team record (always: with ``error`` if it did not finish)."""
        outcome, failure = self.run()
        return self.record(outcome, failure)

    def record(self, outcome: TeamOutcome | None, failure: tuple[str, str] | None) -> TeamResult:
        """The team record of a game :meth:`run` played."""
        return team_result(
            self.ts,
            outcome,
            failure,
            loop=self.stats.summary(),
            t_game_s=self.stats.t_game_s,
            events=self.events.events,
            links={s.name: link_summary(s.link, self.stats) for s in self.sessions},
            last=last_positions(self.players),
            where={} if self.preflight is None else {"preflight": self.preflight.to_json()},
        )

    def run(self) -> tuple[TeamOutcome | None, tuple[str, str] | None]:
        """Connect, start, play, hold; the loop's outcome (None if it did not end), and why not if it did not.

        The reason is ``(terminal_event, error)``: ``interrupted``, ``aborted``, ``link_lost``,
        ``vehicle_disarmed``, ``mode_changed``.
        """
        outcome: TeamOutcome | None = None
        failure: tuple[str, str] | None = None
        stop = list(self.sessions)
        action: AbortAction = "hold"
        warm_up()  # compile / load the solver kernels now: never inside the start procedure or the game
        self.loop.warm_up()
        with self.signals:
            try:
                self.connect()
                self.stats.connected_wall_s = time.monotonic()
                self.bring_to_start()
                self.apply_speed_limits()
                self.apply_gcs_failsafe()
                outcome = self.loop.play()
            except KeyboardInterrupt:
                action = self.on_abort
                sig = self.signals.signal_name
                why = "Ctrl-C" if sig in (None, "SIGINT") else sig
                held = "put into hold" if action == "hold" else f"to {action}"
                failure = ("interrupted", f"interrupted ({why}): {self._all()} {held}")
                self.events(failure[1], "warning")
            except SupervisionError as exc:
                # the vehicle that misbehaved is left alone (a pilot or its own fence action has it); the
                # others hold
                failure = (exc.event, str(exc))
                stop = [session for session in self.sessions if session.name != exc.role]
                if exc.event == FENCE_BREACHED:
                    next(s for s in self.sessions if s.name == exc.role).leave_alone()
                self.events(str(exc), "error")
            except PreflightError as exc:
                failure = ("preflight_failed", str(exc))
                self.events(str(exc), "error")
            except (LinkError, FenceError, SessionError) as exc:
                failure = ("link_lost" if isinstance(exc, LinkLostError) else "aborted", str(exc))
                if isinstance(exc, LinkLostError) and exc.vehicle is not None:
                    self._silent.add(exc.vehicle)
                self.events(str(exc), "error")
            finally:
                self._wind_down([s for s in stop if self._in_hand(s)], action)
        return outcome, failure

    def _all(self) -> str:
        return "both vehicles" if len(self.players) == 2 else "every vehicle"

    def _in_hand(self, session: VehicleSession) -> bool:
        """Still the runner's to hold: not a vehicle that left the game (lost, or a pilot has it)."""
        return all(p.lost is None for p in self.players if p.session is session)

    def _answering(self, session: VehicleSession) -> bool:
        """Worth restoring: not a vehicle whose link was lost (each parameter would wait out its retries).

        Says what stays on one that is not (its game parameters and the game's fence).
        """
        lost = (
            session.name in self._silent
            or any(p.lost == "link_lost" for p in self.players if p.session is session)
            or (not self.lockstep and not session.link_healthy)
        )
        if lost:
            session.event(
                "link lost: its game parameters and the game's fence stay on it (restore them by hand)",
                "warning",
            )
        return not lost

    def _second_press_window(self) -> None:
        """After a Ctrl-C, the vehicles stopped: a second Ctrl-C may still come within SECOND_PRESS_S of it.

        Stopping often takes less than that (every vehicle in its abort mode, the parameters back, in well
        under a second on a good link); the window stays open until SECOND_PRESS_S after the first press, so
        that the second press lands every vehicle (:class:`LandAllNow`) instead of killing the run before its
        result is written.
        """
        sig = self.signals
        if sig.signal_name != "SIGINT":
            return
        end = sig.last_press_s + SECOND_PRESS_S
        if time.monotonic() < end:
            self.events(f"press Ctrl-C again within {SECOND_PRESS_S:g} s to land every vehicle at once")
        while time.monotonic() < end:
            self.ticker.pump_holding()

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
                    if self._answering(session):
                        session.restore_params()
                        session.restore_fence()
                self._second_press_window()
            except LandAllNow:
                self.events("second Ctrl-C: landing every vehicle at once", "warning")
                land_all_now(self.ticker, [s for s in self.sessions if not s.left_alone and self._in_hand(s)])
            self.ticker.mux.flush_attachments()
        self.stats.lockstep_repeats = self.ticker.timebase.repeats
