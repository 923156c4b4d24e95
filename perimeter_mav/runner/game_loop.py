"""The cross-feedback loop of one game: every state in, both strategies, every setpoint out, until the end.

Each tick (:meth:`GameLoop.play`): let one loop period pass (lockstep: until both positions stamped at its
end are in), map both vehicles' states to the game frame, judge the terminal events
(:class:`~perimeter_mav.runner.outcome.TerminalDetector`: interpolated inside the tick), let both strategies
decide on the pair (the paper's cross feedback), shape and send their commands (each player's
:class:`~perimeter_mav.runner.actuation.Actuator`), ask for the next period (lockstep: the setpoints ride in
its advance), measure, record.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.records import TerminalRecord, TickRecord, winner_of
from perimeter_mav.runner.actuation import Actuator
from perimeter_mav.runner.outcome import TerminalDetector
from perimeter_mav.runner.session import VehicleSession
from perimeter_mav.runner.stats import LoopStats
from perimeter_mav.runner.ticker import EventLog, Ticker
from perimeter_mav.scenario import Scenario
from perimeter_mav.strategy import Command, Observation, Strategy
from perimeter_mav.telemetry.base import Recorder

FloatArray = NDArray[np.float64]


@dataclass(slots=True)
class Player:
    """One player of a game: its vehicle, how its commands reach it, its strategy."""

    actuator: Actuator
    strategy: Strategy

    @property
    def session(self) -> VehicleSession:
        """Its vehicle."""
        return self.actuator.session


@dataclass(frozen=True, slots=True)
class Decision:
    """One tick's decision: both commands, both commanded points, when the last setpoint left."""

    t_sent_s: float
    defender: Command
    intruder: Command
    defender_target_g_m: FloatArray
    intruder_target_g_m: FloatArray


class GameLoop:
    """The cross-feedback loop (see the module docstring)."""

    def __init__(
        self,
        scenario: Scenario,
        ticker: Ticker,
        events: EventLog,
        defender: Player,
        intruder: Player,
        *,
        recorder: Recorder,
        stats: LoopStats,
    ) -> None:
        """Nothing happens before :meth:`play`."""
        self.scenario = scenario
        self.ticker = ticker
        self.events = events
        self.defender = defender
        self.intruder = intruder
        self.recorder = recorder
        self.stats = stats

    def play(self) -> tuple[TerminalRecord, TerminalRecord | None]:
        """The loop until the terminal event; returns it and the defender's base record."""
        mux = self.ticker.mux
        mux.in_game = True
        try:
            return self._play()
        finally:
            mux.in_game = False
            mux.flush_attachments()

    def _play(self) -> tuple[TerminalRecord, TerminalRecord | None]:
        s, ticker, stats = self.scenario, self.ticker, self.stats
        dlink, alink = self.defender.session.link, self.intruder.session.link
        self.events("game start")
        t0 = ticker.sim_time_s  # the game clock starts here, on the vehicles' time
        self.recorder.scene(R_m=s.R_m, fence_radius_m=s.fence_radius, fence_altitude_m=s.fence_altitude)
        stats.start((dlink, alink))
        detector = TerminalDetector(s)
        while True:
            ticker.step(fresh_states=True)
            dl, al = dlink.local, alink.local
            assert dl is not None and al is not None
            t = ticker.sim_time_s - t0
            pd = self.defender.session.pos_g()
            pa = self.intruder.session.pos_g()
            # --- terminal events (interpolated between ticks for the exact instant)
            pa_ground = np.array([pa[0], pa[1], 0.0])
            verdict = detector.check(t, pd, pa_ground)
            if verdict.base_reached is not None:
                self.events(f"defender reached the base at t = {verdict.base_reached.t_s:.2f} s")
            if verdict.terminal is not None:
                return self._end(verdict.terminal, t), detector.base_record
            # --- decide and command (on the newest states there are: a stale one is the degraded case)
            t_decide = time.monotonic()
            decision = self.decide_and_send(t, pd, pa, pa_ground)
            t_decided = time.monotonic()
            t_next = (
                ticker.timebase.begin_next()
            )  # lockstep: the targets leave with the next period's advance
            t_sent = decision.t_sent_s if t_next is None else t_next
            self._measure(t_sent, max(dl.rx_mono_s, al.rx_mono_s), t_decide, t_decided)
            self._record(t, pd, pa, decision)
            ticker.mux.flush_attachments()  # the tick's setpoints are out: now the .tlog / ground station
            stats.t_game_s = t

    def _end(self, rec: TerminalRecord, t: float) -> TerminalRecord:
        stats = self.stats
        stats.wall_end_s = time.monotonic()
        stats.cpu_end_s = time.process_time()
        stats.t_game_s = t
        stats.lockstep_repeats = self.ticker.timebase.repeats
        winner = winner_of(rec.event)
        self.events(f"terminal event: {rec.event} at t = {rec.t_s:.2f} s ({winner or 'no'} winner)")
        return rec

    def decide_and_send(self, t: float, pd: FloatArray, pa: FloatArray, pa_ground: FloatArray) -> Decision:
        """One decision of both players on the paired states, and the setpoints sent.

        ``pa_ground``: the intruder's position on the ground (z = 0), as the terminal check saw it.
        """
        defender, intruder = self.defender, self.intruder
        vd, va = defender.session.vel_g(), intruder.session.vel_g()
        if va is not None:
            va[2] = 0.0
        obs = Observation(t, pd, pa_ground, vd, va)
        dcmd = defender.strategy.decide(obs)
        acmd = intruder.strategy.decide(obs)
        dact, aact = defender.actuator, intruder.actuator
        d_pos = dact.surface.target(dcmd)
        a_pos = aact.surface.target(acmd)
        if self.scenario.command_mode == "velocity":
            # Velocity setpoints at the players' speeds toward their segment ends, plus a proportional
            # pull back onto the hemisphere (defender) or the ground / flight level (intruder): the
            # speed is the scenario's, whatever the vehicle's position-controller gains.
            d_vel = dact.surface.velocity(dcmd, pd)
            a_vel = aact.surface.velocity(acmd, pa)
            dact.check_fence(d_pos)
            aact.check_fence(a_pos)
            dact.send_game_velocity(pd, d_vel, dcmd.vel_g_mps)
            t_sent = aact.send_game_velocity(pa, a_vel, acmd.vel_g_mps)
        else:
            dact.send_setpoint(d_pos)
            t_sent = aact.send_setpoint(a_pos)
        return Decision(t_sent, dcmd, acmd, d_pos, a_pos)

    def _measure(self, t_sent: float, newer: float, t_decide: float, t_decided: float) -> None:
        """One tick's latency, its parts, and the pair's state ages."""
        st = self.stats
        st.ticks += 1
        st.latency_us.append((t_sent - newer) * 1e6)
        st.state_to_decide_us.append((t_decide - newer) * 1e6)
        st.decide_us.append((t_decided - t_decide) * 1e6)
        st.send_us.append(max(t_sent - t_decided, 0.0) * 1e6)  # realtime: sent inside the deciding
        timebase = self.ticker.timebase
        age_d = timebase.state_age_s(self.defender.session.link)
        age_a = timebase.state_age_s(self.intruder.session.link)
        st.state_age_ms.append(max(age_d, age_a) * 1e3)
        st.skew_ms.append(abs(age_d - age_a) * 1e3)  # the two states' capture instants apart
        st.lockstep_repeats = timebase.repeats

    def _record(self, t: float, pd: FloatArray, pa: FloatArray, decision: Decision) -> None:
        """The tick to the recorder."""
        dsession, asession = self.defender.session, self.intruder.session
        self.recorder.tick(
            TickRecord(
                t_s=t,
                tick=self.stats.ticks,
                defender_pos_g_m=pd,
                intruder_pos_g_m=pa,
                defender_vel_g_mps=dsession.vel_g(),
                intruder_vel_g_mps=asession.vel_g(),
                defender_quat_wxyz=dsession.link.attitude_q,
                defender_cmd_g_m=decision.defender_target_g_m,
                intruder_cmd_g_m=decision.intruder_target_g_m,
                defender_aim_g_m=decision.defender.aim_g_m,
                intruder_aim_g_m=decision.intruder.aim_g_m,
                decision_latency_us=self.stats.latency_us[-1],
                setpoint_age_ms=self.stats.state_age_ms[-1],
                defender_mode=dsession.link.mode_name,
                intruder_mode=asession.link.mode_name,
            )
        )
