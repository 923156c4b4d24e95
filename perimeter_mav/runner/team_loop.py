"""The cross-feedback loop of a team game on vehicles: every state in, the assignment, every setpoint out.

One loop for every game the runner plays; one defender against one intruder is the special case it plays
bit for bit as the paper's game. Each tick (:meth:`TeamGameLoop.play`):

1. one loop period passes (lockstep: until every position stamped at its end is in); a vehicle that is
   lost, disarms or is taken over meanwhile leaves the game (:meth:`_lose`: its intruders are re-assigned,
   the event log says so), or ends it when the scenario says ``on_vehicle_lost = "abort"`` (a fence breach the autopilot reports always ends it);
2. every vehicle's state in the game frame; the judge (:class:`~perimeter_mav.runner.team_judge.TeamJudge`)
   says which intruders were captured or breached, and which defenders reached the base;
3. the assignment (:mod:`perimeter_mav.game.assignment`, the scenario's policy) over the pairs' payoffs:
   each defender's intruder, each intruder's opponent (the defender threatening it most), every switch with
   its reason in the log; with one defender and one intruder there is nothing to assign;
4. every player's strategy decides against its own pair (the paper's cross feedback, pair by pair); the
   defenders' commands are deconflicted (:mod:`~perimeter_mav.runner.separation`); every command shaped and
   sent by its player's :class:`~perimeter_mav.runner.actuation.Actuator`;
5. the next period asked for (lockstep: the setpoints ride in its advance), measured, recorded.

The game ends when every intruder is out of it (captured, breached, timed out, or its vehicle lost).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.game.assignment import make_policy, max_winning_matching
from perimeter_mav.game.payoff import most_threatening, pair_payoffs
from perimeter_mav.link.errors import LinkError
from perimeter_mav.records import SwitchRecord, TeamTickRecord, TerminalRecord, TickRecord, winner_of
from perimeter_mav.runner.actuation import Actuator, OnHemisphere
from perimeter_mav.runner.assignment_view import AssignmentView, switch_text
from perimeter_mav.runner.separation import SeparationRule, capturing, deconflict, pair_distances, upper_pairs
from perimeter_mav.runner.session import VehicleSession
from perimeter_mav.runner.stats import LoopStats
from perimeter_mav.runner.supervision import FENCE_BREACHED, SupervisionError
from perimeter_mav.runner.team_judge import QUIET, IntruderOut, TeamJudge
from perimeter_mav.runner.ticker import EventLog, Ticker
from perimeter_mav.strategy import Command, GameParams, Observation, Strategy, make_strategy
from perimeter_mav.team_scenario import PlayerSpec, TeamScenario
from perimeter_mav.telemetry.base import Recorder, TeamRecorderProtocol

FloatArray = NDArray[np.float64]
TOP_OF_DOME = np.array([0.0, 0.0, 1.0])  # times R: where an intruder with no defender left sees "one"
#: a defender at most this many base tolerances above the ground, against an intruder it can capture, has
#: the separation rule's priority: the other defender of a pair gives way to it
CAPTURING_OF_BASE_TOLERANCE = 2.0


@dataclass(slots=True)
class TeamPlayer:
    """One player of a team game on its vehicle."""

    spec: PlayerSpec
    index: int  # among the players of its role
    actuator: Actuator
    in_game: bool = True
    lost: str | None = None  # why its vehicle left the game (None: it did not)

    @property
    def session(self) -> VehicleSession:
        """Its vehicle."""
        return self.actuator.session

    @property
    def name(self) -> str:
        """Its name in the scenario."""
        return self.spec.name


@dataclass(slots=True)
class TeamOutcome:
    """How a team game on vehicles went, for the result."""

    out: list[IntruderOut | None]  # per intruder: how it left the game (None: its vehicle was lost first)
    base_records: list[TerminalRecord | None]  # per defender: when it first reached the base
    lost: dict[str, tuple[float, str, str]] = field(default_factory=dict)  # player -> (t_s, why, its event)
    switches: list[SwitchRecord] = field(default_factory=list)
    opponents: list[list[str]] = field(default_factory=list)  # per intruder: the defenders it played
    guaranteed_pairs: dict[int, int] = field(
        default_factory=dict
    )  # the matching at t = 0: defender -> intruder
    t_final_s: float = 0.0
    min_separation_m: float = math.inf  # the closest two defenders came (their telemetry, every tick)


class TeamGameLoop:
    """The loop of a team game (see the module docstring)."""

    def __init__(
        self,
        ts: TeamScenario,
        ticker: Ticker,
        events: EventLog,
        defenders: list[TeamPlayer],
        intruders: list[TeamPlayer],
        *,
        stats: LoopStats,
        recorder: Recorder | None = None,
        team_recorder: TeamRecorderProtocol | None = None,
        separation: SeparationRule | None = None,
        on_vehicle_lost: str = "continue",
    ) -> None:
        """Nothing happens before :meth:`play`."""
        self.ts, self.ticker, self.events = ts, ticker, events
        self.defenders, self.intruders = defenders, intruders
        self.stats = stats
        self.recorder = recorder
        self.team_recorder = team_recorder
        self.separation = separation  # None: no separation rule (the closest approach is still measured)
        self.on_vehicle_lost = on_vehicle_lost
        n, m = len(defenders), len(intruders)
        #: the assignment as the loop keeps it (each defender's intruder, each intruder's opponent, switches)
        self.view = view = AssignmentView(ts)
        self.duel = view.duel  # one defender against one intruder: the paper's game, nothing to assign
        self.v_defender, self.v_intruder = view.v_defender, view.v_intruder
        self.judge = TeamJudge(ts.base, n, m)
        self._defender_strategy: dict[tuple[int, int], Strategy] = {}
        self._intruder_strategy: dict[int, tuple[int | None, Strategy]] = {}
        self.outcome = TeamOutcome([None] * m, [None] * n, opponents=view.opponents, switches=view.switches)
        self._targets: dict[str, FloatArray] = {}  # the last tick's commanded points, by player
        self._t0 = 0.0  # the game's start on the run's clock
        self._players = defenders + intruders
        self._velocity_commands = self.ts.base.command_mode == "velocity"
        #: a one-vs-one game's two strategies (its pair never changes: a lost vehicle ends the game)
        self._duel_strategies = (
            (self.defender_strategy(0, 0), self.intruder_strategy(0, 0)) if self.duel else None
        )

    # ----------------------------------------------------------------- strategies
    def params(self, i: int, k: int) -> GameParams:
        """The strategies' parameters of defender ``i`` against intruder ``k``."""
        s = self.ts.base
        v_d, v_a = float(self.v_defender[i]), float(self.v_intruder[k])
        nu = self.ts.nu if self.ts.nu is not None else v_a / v_d
        return GameParams(
            R=s.R_m,
            nu=min(nu, 1.0),
            dl=s.dl_m,
            dl_prime=s.dl_prime_m,
            v_D=v_d,
            v_A=v_a,
            defender_step=s.defender_step,
            model=s.defender_model,
        )

    def defender_strategy(self, i: int, k: int) -> Strategy:
        """Defender ``i``'s strategy against intruder ``k`` (one per pair it plays, kept)."""
        got = self._defender_strategy.get((i, k))
        if got is None:
            got = self._defender_strategy[(i, k)] = make_strategy(
                "defender", self.defenders[i].spec.strategy, self.params(i, k)
            )
        return got

    def intruder_strategy(self, k: int, j: int | None) -> Strategy:
        """Intruder ``k``'s strategy against defender ``j`` (a fresh one at each change of opponent).

        With no defender left it runs straight in.
        """
        got = self._intruder_strategy.get(k)
        if got is None or got[0] != j:
            name = self.intruders[k].spec.strategy if j is not None else "straight"
            params = self.params(0 if j is None else j, k)
            got = self._intruder_strategy[k] = (j, make_strategy("intruder", name, params))
        return got[1]

    def warm_up(self) -> None:
        """Compile (or load from numba's cache) the assignment's kernels now, never inside the game."""
        D = np.array([[5.0, 0.0, 8.0], [0.0, 5.0, 8.0]])
        A = np.array([[20.0, 3.0, 0.0], [3.0, 20.0, 0.0]])
        pay = pair_payoffs(D, A, 1.0, 0.9, 10.0)
        max_winning_matching(pay)
        most_threatening(pay)
        if not self.duel:
            make_policy(self.ts.policy).assign(
                D, A, R=10.0, defender_speed_mps=np.ones(2), intruder_speed_mps=np.ones(2), payoff=pay
            )  # (a throwaway policy: the game's own starts unassigned)

    # ----------------------------------------------------------------- the loop
    def play(self) -> TeamOutcome:
        """The loop until every intruder is out of the game; how it went."""
        mux = self.ticker.mux
        mux.in_game = True
        try:
            return self._play()
        finally:
            mux.in_game = False
            mux.flush_attachments()

    def _play(self) -> TeamOutcome:
        ticker, stats = self.ticker, self.stats
        self.events("game start")
        t0 = self._t0 = ticker.sim_time_s  # the game clock starts here, on the vehicles' time
        self._scene()
        stats.start([p.session.link for p in self.defenders + self.intruders])
        while True:
            self._step()
            t = ticker.sim_time_s - t0
            pd = [p.session.pos_g() for p in self.defenders]
            pa = [p.session.pos_g() for p in self.intruders]
            pa_ground = [np.array([a[0], a[1], 0.0]) for a in pa]
            if self._judge(t, pd, pa_ground):
                return self._end(t)
            t_decide = time.monotonic()
            pair = None  # the one-vs-one game's two commands
            if self.duel:
                pair = self._decide_duel(t, pd[0], pa_ground[0])
                t_sent = self._send_duel(pd[0], pa[0], pair)
            else:
                t_sent = self._send(pd, pa, self._decide(t, pd, pa_ground))
            t_decided = time.monotonic()
            t_next = (
                ticker.timebase.begin_next()
            )  # lockstep: the targets leave with the next period's advance
            self._measure(t_next if t_next is not None else t_sent, t_decide, t_decided)
            self._record(t, pd, pa, pair)
            ticker.mux.flush_attachments()  # the tick's setpoints are out: now the .tlog / ground station
            stats.t_game_s = t

    def _scene(self) -> None:
        s = self.ts.base
        if self.recorder is not None:
            self.recorder.scene(R_m=s.R_m, fence_radius_m=s.fence_radius, fence_altitude_m=s.fence_altitude)
        if self.team_recorder is not None:
            self.team_recorder.scene(
                R_m=s.R_m,
                fence_radius_m=s.fence_radius,
                fence_altitude_m=s.fence_altitude,
                defenders=[p.name for p in self.defenders],
                intruders=[p.name for p in self.intruders],
            )

    def _step(self) -> None:
        """One period on every vehicle still in the game; a vehicle that fails meanwhile leaves it."""
        try:
            self.ticker.step(fresh_states=True)
            return
        except (SupervisionError, LinkError) as exc:
            self._lose_or_raise(exc)
        while True:
            try:
                self.ticker.finish_step(fresh_states=True)
                return
            except (SupervisionError, LinkError) as exc:
                self._lose_or_raise(exc)

    def _lose_or_raise(self, exc: SupervisionError | LinkError) -> None:
        name = exc.role if isinstance(exc, SupervisionError) else exc.vehicle
        player = next((p for p in self.defenders + self.intruders if p.name == name and p.in_game), None)
        # a fence breach the autopilot reports is a safety event: the whole game ends (every other vehicle held)
        breach = isinstance(exc, SupervisionError) and exc.event == FENCE_BREACHED
        if player is None or self.on_vehicle_lost == "abort" or self.duel or breach:
            raise exc
        self._lose(player, exc)

    def _lose(self, player: TeamPlayer, exc: SupervisionError | LinkError) -> None:
        """The player's vehicle leaves the game: time no longer waits for it, its pairs are re-assigned."""
        t = self.ticker.sim_time_s - self._t0  # game time
        event = exc.event if isinstance(exc, SupervisionError) else "link_lost"
        player.in_game = False
        player.lost = event
        self.outcome.lost[player.name] = (t, str(exc), event)
        self.ticker.retire(player.name, player.session.link)
        if player.spec.role == "intruder":
            self.judge.intruder_in[player.index] = False
            self.events(f"{player.name} is out of the game ({event}): {exc}", "error")
            return
        self.view.defender_left(player.name)  # the team changed: the assignment is made afresh without it
        self.events(
            f"{player.name} is out of the game ({event}): {exc}; the assignment is made afresh without it",
            "error",
        )

    def _judge(self, t: float, pd: list[FloatArray], pa_ground: list[FloatArray]) -> bool:
        """The tick's events; True when every intruder is out of the game."""
        verdict = self.judge.check(
            t,
            pd,
            pa_ground,
            opponent=self.view.opponent,
            target=self.view.target,
            defender_in=None if self.duel else [p.in_game for p in self.defenders],
            can_capture=None if self.duel else self.view.can_capture,
        )
        if verdict is QUIET:  # (an intruder still plays: the judge's and the players' in_game agree)
            return False
        for i, rec in verdict.based:
            self.outcome.base_records[i] = rec
            self.events(f"{self.defenders[i].name} reached the base at t = {rec.t_s:.2f} s")
        over = verdict.over
        for o in verdict.out:
            self.outcome.out[o.intruder] = o
            self.intruders[o.intruder].in_game = False
            if not over:  # the game goes on without it: it stops where it is (at the end everyone holds)
                self.intruders[o.intruder].session.stop_playing()
            if not self.duel:
                by = "" if o.defender is None else f" ({self.defenders[o.defender].name})"
                self.events(
                    f"{self.intruders[o.intruder].name}: {o.record.event}{by} at t = {o.record.t_s:.2f} s"
                )
        return verdict.over or not any(p.in_game for p in self.intruders)

    def _end(self, t: float) -> TeamOutcome:
        stats = self.stats
        stats.wall_end_s = time.monotonic()
        stats.cpu_end_s = time.process_time()
        stats.t_game_s = t
        stats.lockstep_repeats = self.ticker.timebase.repeats
        last = max((o for o in self.outcome.out if o is not None), key=lambda o: o.record.t_s, default=None)
        self.outcome.t_final_s = last.record.t_s if last is not None else t
        self.outcome.guaranteed_pairs = self.view.guaranteed_pairs or {}
        if self.duel and last is not None:
            rec = last.record
            winner = winner_of(rec.event)
            self.events(f"terminal event: {rec.event} at t = {rec.t_s:.2f} s ({winner or 'no'} winner)")
        else:
            out = [o for o in self.outcome.out if o is not None]
            captures = sum(o.record.event == "capture" for o in out)
            breaches = sum(o.record.event == "breach" for o in out)
            self.events(
                f"game over at t = {self.outcome.t_final_s:.2f} s: {captures} captured, {breaches} breached"
            )
        return self.outcome

    # ----------------------------------------------------------------- deciding
    def _assign(self, t: float, pd: list[FloatArray], pa_ground: list[FloatArray]) -> None:
        """The tick's assignment and opponents (nothing to assign in a one-vs-one game); its switches said."""
        switches = self.view.update(
            t, pd, pa_ground, [p.in_game for p in self.defenders], [p.in_game for p in self.intruders]
        )
        for sw in switches:
            self.events(switch_text(sw))

    def _decide(self, t: float, pd: list[FloatArray], pa_ground: list[FloatArray]) -> dict[str, Command]:
        """Every player's command on its own pair (players out of the game decide nothing)."""
        self._assign(t, pd, pa_ground)
        target, opponent = self.view.target, self.view.opponent
        vd = [p.session.vel_g() for p in self.defenders]
        va = []
        for p in self.intruders:
            v = p.session.vel_g()
            if v is not None:
                v[2] = 0.0
            va.append(v)
        commands: dict[str, Command] = {}
        for i, p in enumerate(self.defenders):
            if not p.in_game:
                continue
            k = target[i]
            if k is None or not self.intruders[k].in_game:
                commands[p.name] = Command(pd[i].copy(), np.zeros(3), None, None)  # nobody to play: hold
                continue
            obs = Observation(t, pd[i], pa_ground[k], vd[i], va[k])
            commands[p.name] = self.defender_strategy(i, k).decide(obs)
        for k, p in enumerate(self.intruders):
            if not p.in_game:
                continue
            j = opponent[k]
            if j is not None and self.defenders[j].in_game:
                obs = Observation(t, pd[j], pa_ground[k], vd[j], va[k])
            else:
                j = None
                obs = Observation(t, TOP_OF_DOME * self.ts.R_m, pa_ground[k], None, va[k])
            commands[p.name] = self.intruder_strategy(k, j).decide(obs)
        self._deconflict(pd, commands)
        return commands

    def _decide_duel(self, t: float, pd: FloatArray, pa_ground: FloatArray) -> tuple[Command, Command]:
        """The one-vs-one game's two commands: :meth:`_decide` for one pair, without its bookkeeping.

        The paper's cross feedback: both players decide on the same pair of states.
        """
        if self.view.guaranteed_pairs is None:
            self._assign(t, [pd], [pa_ground])  # (the matching at t = 0, for the result; nothing to assign)
        assert self._duel_strategies is not None
        defender, intruder = self._duel_strategies
        va = self.intruders[0].session.vel_g()
        if va is not None:
            va[2] = 0.0
        obs = Observation(t, pd, pa_ground, self.defenders[0].session.vel_g(), va)
        return defender.decide(obs), intruder.decide(obs)

    def _deconflict(self, pd: list[FloatArray], commands: dict[str, Command]) -> None:
        """The defenders' commanded velocities kept apart (the separation rule); the closest pair noted.

        A defender low above the base against an intruder it can capture goes first: the other of the pair
        gives way (:func:`~perimeter_mav.runner.separation.capturing`).
        """
        playing = [i for i, p in enumerate(self.defenders) if p.in_game]
        if len(playing) < 2:
            return
        positions = np.array([pd[i] for i in playing])
        dist = pair_distances(positions)
        closest = float(dist[upper_pairs(len(playing))].min())
        self.outcome.min_separation_m = min(self.outcome.min_separation_m, closest)
        if self.separation is None:
            return
        names = [self.defenders[i].name for i in playing]
        vel = np.array([commands[n].vel_g_mps for n in names])
        floor = self.defenders[playing[0]].actuator.surface
        floor_m = floor.floor_m if isinstance(floor, OnHemisphere) and floor.floor_m > 0.0 else None
        low_m = CAPTURING_OF_BASE_TOLERANCE * self.ts.base.base_tolerance_m
        first = capturing(
            positions,
            [self.view.target[i] for i in playing],
            low_m=low_m,
            can_capture=self.view.can_capture[playing],
        )
        new, acted = deconflict(
            positions, vel, self.separation, floor_m=floor_m, distances_m=dist, first=first
        )
        for row, name in enumerate(names):
            if any(row in pair for pair in acted):
                cmd = commands[name]
                dv = new[row] - cmd.vel_g_mps
                speed = max(float(np.linalg.norm(cmd.vel_g_mps)), 1e-9)
                # carrot mode: the segment end moves with the velocity (it is reached in dl / v)
                pos = cmd.pos_g_m + dv * (self.ts.base.dl_m / speed)
                commands[name] = replace(cmd, pos_g_m=pos, vel_g_mps=new[row])

    def _send(self, pd: list[FloatArray], pa: list[FloatArray], commands: dict[str, Command]) -> float:
        """Every command shaped and sent (all fence-checked first); the time the last one left."""
        shaped = []
        for p, pos in zip(self._players, pd + pa, strict=True):
            cmd = commands.get(p.name)
            if cmd is not None:
                shaped.append((p.actuator, cmd, pos, p.actuator.surface.target(cmd)))
        t_sent = time.monotonic()
        if self._velocity_commands:
            # Velocity setpoints at the players' speeds toward their segment ends, plus a proportional
            # pull back onto the hemisphere (defenders) or the ground / flight level (intruders): the
            # speed is the scenario's, whatever the vehicle's position-controller gains.
            velocities = [act.surface.velocity(cmd, pos) for act, cmd, pos, _ in shaped]
            for act, _, _, target in shaped:
                act.check_fence(target)
            for (act, cmd, pos, _), vel in zip(shaped, velocities, strict=True):
                t_sent = act.send_game_velocity(pos, vel, cmd.vel_g_mps)
        else:
            for act, _, _, target in shaped:
                t_sent = act.send_setpoint(target)
        if self.recorder is not None:  # the one-vs-one view draws the commanded points
            self._targets = {act.name: target for act, _, _, target in shaped}
        return t_sent

    def _send_duel(self, pd: FloatArray, pa: FloatArray, commands: tuple[Command, Command]) -> float:
        """:meth:`_send` for the one-vs-one game's two commands (both fence-checked first); the send time."""
        d, a = self.defenders[0].actuator, self.intruders[0].actuator
        dcmd, acmd = commands
        d_target, a_target = d.surface.target(dcmd), a.surface.target(acmd)
        if self.recorder is not None:
            self._targets = {d.name: d_target, a.name: a_target}
        if self._velocity_commands:
            d_vel, a_vel = d.surface.velocity(dcmd, pd), a.surface.velocity(acmd, pa)
            d.check_fence(d_target)
            a.check_fence(a_target)
            d.send_game_velocity(pd, d_vel, dcmd.vel_g_mps)
            return a.send_game_velocity(pa, a_vel, acmd.vel_g_mps)
        d.send_setpoint(d_target)
        return a.send_setpoint(a_target)

    # ----------------------------------------------------------------- measuring
    def _measure(self, t_sent: float, t_decide: float, t_decided: float) -> None:
        """One tick's latency, its parts, and the players' state ages."""
        st = self.stats
        playing = [p for p in self._players if p.in_game]
        newer = max(p.session.link.local.rx_mono_s for p in playing if p.session.link.local is not None)
        st.ticks += 1
        st.latency_us.append((t_sent - newer) * 1e6)
        st.state_to_decide_us.append((t_decide - newer) * 1e6)
        st.decide_us.append((t_decided - t_decide) * 1e6)
        st.send_us.append(max(t_sent - t_decided, 0.0) * 1e6)  # realtime: sent inside the deciding
        timebase = self.ticker.timebase
        ages = [timebase.state_age_s(p.session.link) for p in playing]
        st.state_age_ms.append(max(ages) * 1e3)
        st.skew_ms.append((max(ages) - min(ages)) * 1e3)  # the states' capture instants apart
        st.lockstep_repeats = timebase.repeats

    def _record(
        self, t: float, pd: list[FloatArray], pa: list[FloatArray], pair: tuple[Command, Command] | None
    ) -> None:
        if self.recorder is not None and pair is not None:
            self._record_duel(t, pd[0], pa[0], pair)
        if self.team_recorder is not None:
            out = self.outcome.out
            events = tuple("" if o is None else o.record.event for o in out)
            self.team_recorder.tick(
                TeamTickRecord(
                    t_s=t,
                    tick=self.stats.ticks,
                    defender_pos_g_m=np.array(pd),
                    intruder_pos_g_m=np.array(pa),
                    intruder_active=np.array([p.in_game for p in self.intruders]),
                    intruder_event=events,
                    target=self.view.target,
                    breaching_rad=self.view.breaching_rad.copy(),
                    captures=events.count("capture"),
                    breaches=events.count("breach"),
                )
            )

    def _record_duel(self, t: float, pd: FloatArray, pa: FloatArray, pair: tuple[Command, Command]) -> None:
        """A one-vs-one tick as the one-vs-one recorder draws it."""
        assert self.recorder is not None
        dp, ap = self.defenders[0], self.intruders[0]
        dcmd, acmd = pair
        self.recorder.tick(
            TickRecord(
                t_s=t,
                tick=self.stats.ticks,
                defender_pos_g_m=pd,
                intruder_pos_g_m=pa,
                defender_vel_g_mps=dp.session.vel_g(),
                intruder_vel_g_mps=ap.session.vel_g(),
                defender_quat_wxyz=dp.session.link.attitude_q,
                defender_cmd_g_m=self._targets[dp.name],
                intruder_cmd_g_m=self._targets[ap.name],
                defender_aim_g_m=dcmd.aim_g_m,
                intruder_aim_g_m=acmd.aim_g_m,
                decision_latency_us=self.stats.latency_us[-1],
                setpoint_age_ms=self.stats.state_age_ms[-1],
                defender_mode=dp.session.link.mode_name,
                intruder_mode=ap.session.link.mode_name,
            )
        )
