"""Plays one game over two MAVLink links: start procedure, cross-feedback loop, terminal event, results.

The same code flies the project's own ``perimeter-sim`` vehicles (realtime or lockstep), ArduPilot
(Copter defender, Rover intruder, GUIDED) and PX4 (OFFBOARD).

Lockstep: with ``lockstep=True`` the runner owns time. Each tick it asks both vehicles to advance one loop
period (MAV_CMD_USER_1, see docs/sim-mavlink.md), waits until both have acknowledged (all of the period's
telemetry has arrived by then), pairs their states, decides, and sends the setpoints; the vehicles apply
them at the same sim instant. Realtime: a tick runs when a new state has arrived and a loop period has
passed since the last tick.
"""

from __future__ import annotations

import contextlib
import math
import selectors
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.game.breaching import warm_up
from perimeter_mav.game.frames import relative_config
from perimeter_mav.game.pointgame import (
    PointGameConfig,
    PointGameResult,
    l_d_over_R,
    l_s_over_R,
    play_point_game,
)
from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.frames import GameFrameMap
from perimeter_mav.link.vehicle_link import LinkError, LinkLostError, VehicleLink
from perimeter_mav.mavwire import mavlink2 as M
from perimeter_mav.runner.scenario import Scenario
from perimeter_mav.strategy import Command, GameParams, Observation, make_strategy
from perimeter_mav.telemetry.base import NullRecorder, Recorder

FloatArray = NDArray[np.float64]


LOCKSTEP_SPIN_S = 0.002  # lockstep: busy-poll this long for the fresh states before blocking in select
LOCKSTEP_TIMEOUT_S = 5.0  # a lockstep vehicle that does not answer an advance within this is lost
RADIAL_GAIN_PER_S = 1.0  # velocity mode: m/s of correction per metre off the hemisphere / flight level


class FenceError(RuntimeError):
    """A setpoint would leave the scenario's fence: the game is aborted and both vehicles hold."""


class GameAbortedError(RuntimeError):
    """The game could not be played to its end (the result says why)."""


@dataclass(slots=True)
class LoopStats:
    """Per-tick measurements of the cross-feedback loop."""

    ticks: int = 0
    latency_us: list[float] = field(default_factory=list)  # newer state's arrival -> last setpoint sent
    state_age_ms: list[float] = field(default_factory=list)  # age of the older state at decision time
    skew_ms: list[float] = field(default_factory=list)  # |t_vehicle_D - t_vehicle_A| of the pair
    wall_start_s: float = 0.0
    wall_end_s: float = 0.0
    t_game_s: float = 0.0

    def summary(self) -> dict[str, float | int | None]:
        """The loop statistics of the result JSON."""
        wall = max(self.wall_end_s - self.wall_start_s, 1e-9)

        def pct(values: list[float], q: float) -> float | None:
            if not values:
                return None
            return float(np.percentile(values, q))

        return {
            "ticks": self.ticks,
            "rate_hz": self.ticks / wall if self.ticks else 0.0,
            "wall_s": wall,
            "realtime_factor": self.t_game_s / wall if self.ticks else None,
            "decision_latency_us_median": statistics.median(self.latency_us) if self.latency_us else None,
            "decision_latency_us_p99": pct(self.latency_us, 99),
            "setpoint_age_ms_median": statistics.median(self.state_age_ms) if self.state_age_ms else None,
            "setpoint_age_ms_max": max(self.state_age_ms) if self.state_age_ms else None,
            "state_skew_ms_max": max(self.skew_ms) if self.skew_ms else None,
        }


@dataclass(slots=True)
class _Agent:
    role: str
    link: VehicleLink
    frame: GameFrameMap | None = None
    is_air: bool = True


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
        center: tuple[float, float, float] | None = None,
    ) -> None:
        self.s = scenario
        self.lockstep = lockstep
        self.rec: Recorder = recorder or NullRecorder()
        self.log = log
        self.center = GeoOrigin(*(center or scenario.center))
        self.d = _Agent("defender", defender)
        self.a = _Agent("intruder", intruder, is_air=scenario.intruder_vehicle == "quad")
        self.stats = LoopStats()
        self.t_game_s = 0.0
        self.sim_time_s = 0.0
        self.events: list[dict[str, Any]] = []
        params = GameParams(
            R=scenario.R_m,
            nu=scenario.nu,
            dl=scenario.dl_m,
            dl_prime=scenario.dl_prime_m,
            v_D=scenario.defender_speed_mps,
            v_A=scenario.intruder_speed_mps,
            defender_step=scenario.defender_step,
        )
        self.params = params
        self.defender_strategy = make_strategy("defender", scenario.defender_strategy, params)
        self.intruder_strategy = make_strategy("intruder", scenario.intruder_strategy, params)
        self._last_hb_s = 0.0
        # Setpoints re-sent on every step while the start procedure blocks (PX4 leaves OFFBOARD after
        # COM_OF_LOSS_T without them, ArduPilot's velocity targets time out).
        self._stream: dict[str, FloatArray] = {}
        self._advance_in_flight = False
        self._telemetry_hz = 50.0
        self.spin_s = LOCKSTEP_SPIN_S
        self._restore: list[tuple[_Agent, str, float]] = []
        self._sel = selectors.DefaultSelector()
        for link in (defender, intruder):
            self._sel.register(link.fileno(), selectors.EVENT_READ)

    # ----------------------------------------------------------------- time
    def _wait_any(self, timeout_s: float, *, until_position: bool = False) -> None:
        """Wait until either link has data (or the timeout), then decode what is there on both."""
        if timeout_s > 0 and not (self.d.link.has_pending or self.a.link.has_pending):
            self._sel.select(timeout_s)
        self.d.link.pump(until_position=until_position)
        self.a.link.pump(until_position=until_position)

    def _collect_acks(self) -> None:
        """Wait for the ACKs of the advance in flight (lockstep)."""
        links = (self.d.link, self.a.link)
        deadline = time.monotonic() + LOCKSTEP_TIMEOUT_S
        while not all(link.advance_done() for link in links):
            if time.monotonic() > deadline:
                silent = [lk.name for lk in links if not lk.advance_done()]
                raise LinkLostError(
                    f"{', '.join(silent)}: no answer to the lockstep advance within {LOCKSTEP_TIMEOUT_S:g} s"
                )
            self._wait_any(0.05)
        self._advance_in_flight = False

    def step(self, *, fresh_states: bool = False) -> None:
        """Let time pass by one loop period: lockstep advance of both, or wait for realtime data.

        Lockstep: asks both vehicles to advance and, by default, waits for both acknowledgements (all of
        the period's telemetry is in). With ``fresh_states`` it returns as soon as both vehicles' positions
        stamped at the end of the period have arrived (the game loop decides then; the acknowledgements are
        collected before the next advance).
        """
        links = (self.d.link, self.a.link)
        if self.lockstep:
            if self._advance_in_flight:
                self._collect_acks()
            for link in links:
                link.advance(self.s.dt_s)
            self._advance_in_flight = True
            self.sim_time_s += self.s.dt_s
            if fresh_states:
                deadline = time.monotonic() + LOCKSTEP_TIMEOUT_S
                t_end = [lk.local.t_vehicle_s + self.s.dt_s - 0.5e-3 if lk.local else 0.0 for lk in links]

                def fresh() -> bool:
                    return all(
                        lk.local is not None and lk.local.t_vehicle_s >= t
                        for lk, t in zip(links, t_end, strict=True)
                    )

                spin_until = time.monotonic() + self.spin_s
                while not fresh():
                    if all(lk.advance_done() for lk in links):
                        break  # the period's telemetry is all in (stream not aligned): use the latest
                    now = time.monotonic()
                    if now > deadline:
                        raise LinkLostError("no positions after the lockstep advance within 5 s")
                    # Poll without sleeping for a moment (a process woken from select decides on cold
                    # caches), then block.
                    self._wait_any(0.0 if now < spin_until else 0.05, until_position=True)
            else:
                self._collect_acks()
        else:
            # Realtime: the vehicles own the clock (possibly sped up); a tick is due when the defender's
            # own time has advanced one loop period. Without fresh telemetry, fall back to wall time.
            link = self.d.link
            start_vehicle_t = link.local.t_vehicle_s if link.local is not None else None
            end = time.monotonic() + self.s.dt_s
            while True:
                now_t = link.local.t_vehicle_s if link.local is not None else None
                if start_vehicle_t is not None and now_t is not None:
                    # within half a telemetry sample of one loop period: ticks average the loop rate
                    if now_t - start_vehicle_t >= self.s.dt_s - 0.5 / self._telemetry_hz:
                        self.sim_time_s += now_t - start_vehicle_t
                        break
                elif time.monotonic() >= end:
                    self.sim_time_s += self.s.dt_s
                    break
                if time.monotonic() > end + link.link_timeout_s:
                    break  # check_alive below names the silent vehicle
                self._wait_any(0.005)
        for role, pos in self._stream.items():
            self.send_setpoint(self.d if role == "defender" else self.a, pos)
        now = time.monotonic()
        if now - self._last_hb_s >= 1.0:
            for link in links:
                link.send_gcs_heartbeat()
            self._last_hb_s = now
        for link in links:
            link.check_alive()

    def _event(self, text: str) -> None:
        self.events.append({"t_s": round(self.sim_time_s, 6), "text": text})
        self.rec.event(self.sim_time_s, text)
        self.log(f"[{self.sim_time_s:8.2f} s] {text}")

    # ----------------------------------------------------------------- positions
    def pos_g(self, agent: _Agent) -> FloatArray:
        """Latest game-frame position of an agent."""
        assert agent.frame is not None and agent.link.local is not None
        return agent.frame.ned_to_game(agent.link.local.pos_ned_m)

    def _check_fence(self, role: str, pos_g_m: FloatArray) -> None:
        horizontal = math.hypot(float(pos_g_m[0]), float(pos_g_m[1]))
        if horizontal > self.s.fence_radius or pos_g_m[2] > self.s.fence_altitude:
            raise FenceError(
                f"{role} setpoint {np.round(pos_g_m, 2).tolist()} is outside the fence "
                f"(radius {self.s.fence_radius:g} m, altitude {self.s.fence_altitude:g} m): aborted, both holding"
            )

    def send_velocity(self, agent: _Agent, vel_g_mps: FloatArray) -> float:
        """Velocity-only setpoint (position ignored), mapped to the vehicle's frame; returns the send time."""
        assert agent.frame is not None
        return agent.link.send_local_setpoint(None, agent.frame.game_vel_to_ned(vel_g_mps))

    def send_setpoint(self, agent: _Agent, pos_g_m: FloatArray, vel_g_mps: FloatArray | None = None) -> float:
        """Fence-check, map to the vehicle's frame and send; returns the send time."""
        self._check_fence(agent.role, pos_g_m)
        assert agent.frame is not None
        vel_ned = None if vel_g_mps is None else agent.frame.game_vel_to_ned(vel_g_mps)
        if self.s.setpoint_frame == "global":
            lat, lon, alt = agent.frame.game_to_geodetic(pos_g_m)
            return agent.link.send_global_setpoint(lat, lon, alt, vel_ned)
        return agent.link.send_local_setpoint(agent.frame.game_to_ned(pos_g_m), vel_ned)

    # ----------------------------------------------------------------- start procedure
    def connect(self) -> None:
        """Heartbeats, flavours, telemetry rates, origins and frame maps of both vehicles."""
        for agent in (self.d, self.a):
            hb = agent.link.connect(10.0, pump=self.step if self.lockstep else None)
            self._event(
                f"{agent.role}: {agent.link.flavour} sysid {hb.sysid} comp {hb.compid} "
                f"({'rover' if agent.link.is_rover else 'air'}) in {agent.link.mode_name}"
            )
        # Lockstep: positions at the loop rate, aligned with the end of each advance; realtime: faster than
        # the loop so that a fresh state is always near.
        rate = self.s.loop_rate_hz if self.lockstep else max(self.s.loop_rate_hz * 2.0, 50.0)
        self._telemetry_hz = rate
        for agent in (self.d, self.a):
            link = agent.link
            pump = self.step if self.lockstep else None
            # What the game needs, at the rates it needs; the rest of the default streams slowed to 2 Hz
            # on this link (less to decode between a state's arrival and the decision).
            link.request_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, rate, pump=pump)
            link.request_interval(M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 10.0, pump=pump)
            for msg_id in (
                M.MAVLINK_MSG_ID_ATTITUDE,
                M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                M.MAVLINK_MSG_ID_ODOMETRY,
                M.MAVLINK_MSG_ID_GPS_RAW_INT,
                M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
                M.MAVLINK_MSG_ID_VFR_HUD,
            ):
                link.request_interval(msg_id, 2.0, required=False, pump=pump)
            for msg_id in (M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN):
                # not every autopilot answers both; one of them is enough
                with contextlib.suppress(LinkError):
                    link.request_message(msg_id, pump=pump)

            def located(lk: VehicleLink = link, pump: Callable[[], None] | None = pump) -> bool:
                if pump is not None:
                    pump()
                return bool((lk.home or lk.origin_geo) and lk.local)

            link.wait_until(located, 10.0, "HOME_POSITION / GPS_GLOBAL_ORIGIN and LOCAL_POSITION_NED")
            agent.frame = GameFrameMap(self.center, link.geo_origin())
            self._event(
                f"{agent.role}: local origin at {np.round(agent.frame.b, 3).tolist()} m in the game frame"
            )

    def start_points(self) -> tuple[FloatArray, FloatArray]:
        """Game-frame start points from z0 and R (defender at azimuth 0)."""
        s = self.s
        d0 = s.R_m * np.array([math.cos(s.phi0_rad), 0.0, math.sin(s.phi0_rad)])
        a0 = s.r0_m * np.array([math.cos(s.psi0_rad), math.sin(s.psi0_rad), 0.0])
        if self.a.is_air:
            a0[2] = s.intruder_altitude_m
        return d0, a0

    def _hold_mode(self, link: VehicleLink) -> str:
        if link.flavour == "px4":
            return "AUTO.LOITER"
        return "HOLD" if link.is_rover else "BRAKE"

    def bring_to_start(self) -> None:
        """Arm, take off (air vehicles), fly both to their start points and hold there."""
        d0, a0 = self.start_points()
        pump = self.step
        for agent, _goal in ((self.d, d0), (self.a, a0)):
            link = agent.link
            here = self.pos_g(agent)
            if link.flavour == "px4":
                self._stream[agent.role] = here  # PX4 wants setpoints streaming before OFFBOARD
                for _ in range(max(int(1.0 / self.s.dt_s), 5)):
                    pump()
                link.set_mode("OFFBOARD", pump=pump)
                link.arm(pump=pump)
            else:
                link.set_mode("GUIDED", pump=pump)
                link.arm(pump=pump)
                if agent.is_air:
                    alt = self.s.takeoff_altitude_m if agent is self.d else self.s.intruder_altitude_m
                    link.takeoff(alt, pump=pump)
            self._event(f"{agent.role}: armed in {link.mode_name}")
        self._stream.clear()
        # Climb first (air vehicles), then go to the start points.
        deadline = self.sim_time_s + self.s.start_timeout_s
        climb_d = self.pos_g(self.d).copy()
        climb_d[2] = max(self.s.takeoff_altitude_m, 0.5)
        phase = "climb"
        while True:
            pd = self.pos_g(self.d)
            pa = self.pos_g(self.a)
            if phase == "climb":
                self.send_setpoint(self.d, climb_d)
                self.send_setpoint(self.a, a0 if not self.a.is_air else np.array([pa[0], pa[1], a0[2]]))
                if pd[2] > climb_d[2] - 0.3:
                    phase = "transit"
            else:
                self.send_setpoint(self.d, d0)
                self.send_setpoint(self.a, a0)
                vd = np.linalg.norm(self.d.link.local.vel_ned_mps) if self.d.link.local else 1.0
                va = np.linalg.norm(self.a.link.local.vel_ned_mps) if self.a.link.local else 1.0
                ed = np.linalg.norm(pd - d0)
                ea = np.linalg.norm((pa - a0)[:2])
                if ed < self.s.start_tolerance_m and ea < self.s.start_tolerance_m and vd < 0.2 and va < 0.2:
                    self._event(f"both at start: defender error {ed:.3f} m, intruder error {ea:.3f} m")
                    return
            if self.sim_time_s > deadline:
                raise GameAbortedError(
                    f"vehicles did not reach their start points within {self.s.start_timeout_s:g} s "
                    f"(defender {np.round(pd, 2).tolist()} -> {np.round(d0, 2).tolist()}, "
                    f"intruder {np.round(pa, 2).tolist()} -> {np.round(a0, 2).tolist()})"
                )
            self.step()

    def _speed_params(self, agent: _Agent, speed_mps: float) -> dict[str, float]:
        """The autopilot parameters that cap an agent's speed at ``speed_mps`` (their own units)."""
        link = agent.link
        if link.flavour == "px4":
            if link.is_rover:
                return {"RO_SPEED_LIM": speed_mps}
            return {"MPC_XY_VEL_MAX": speed_mps, "MPC_Z_VEL_MAX_UP": speed_mps, "MPC_Z_VEL_MAX_DN": speed_mps}
        if link.is_rover:
            return {"CRUISE_SPEED": speed_mps, "WP_SPEED": speed_mps}
        cms = speed_mps * 100.0
        return {"WPNAV_SPEED": cms, "WPNAV_SPEED_UP": cms, "WPNAV_SPEED_DN": cms}

    def apply_speed_limits(self) -> None:
        """Carrot mode: cap each vehicle at its player's speed, remembering the old values."""
        pump = self.step if self.lockstep else None
        for agent, speed in ((self.d, self.s.defender_speed_mps), (self.a, self.s.intruder_speed_mps)):
            for name, value in self._speed_params(agent, speed).items():
                try:
                    old = agent.link.get_param(name, pump=pump)
                    agent.link.set_param(name, value, pump=pump)
                except LinkError:
                    continue  # this autopilot does not have that parameter
                self._restore.append((agent, name, old))
            self._event(f"{agent.role}: speed limited to {speed:g} m/s for the game")

    def restore_params(self) -> None:
        """Put back the parameters changed for the game (best effort)."""
        pump = self.step if self.lockstep else None
        while self._restore:
            agent, name, old = self._restore.pop()
            try:
                agent.link.set_param(name, old, pump=pump)
            except Exception as exc:  # restoring must not mask the outcome
                self._event(f"{agent.role}: could not restore {name} = {old:g}: {exc}")

    # ----------------------------------------------------------------- the game
    def play(self) -> dict[str, Any]:
        """The cross-feedback loop until the terminal event; returns the terminal record."""
        s = self.s
        R = s.R_m
        t0 = self.sim_time_s
        warm_up()  # compile / load the solver kernels before the clock starts
        self._event("game start")
        self.rec.scene(R_m=R, fence_radius_m=s.fence_radius, fence_altitude_m=s.fence_altitude)
        self.stats.wall_start_s = time.monotonic()
        prev: tuple[float, FloatArray, FloatArray] | None = None
        base_record: dict[str, Any] | None = None
        last_seq = (-1, -1)
        while True:
            self.step(fresh_states=True)
            dl, al = self.d.link.local, self.a.link.local
            assert dl is not None and al is not None
            if not self.lockstep and (dl.seq, al.seq) == last_seq:
                continue
            last_seq = (dl.seq, al.seq)
            t = self.sim_time_s - t0
            pd = self.pos_g(self.d)
            pa = self.pos_g(self.a)
            pa_ground = np.array([pa[0], pa[1], 0.0])
            cfg = relative_config(pd, pa_ground)
            r = cfg.r_m
            z_d = float(pd[2])
            # --- terminal events (interpolated between ticks for the exact instant)
            hit: str | None = None
            if r <= R:
                hit = "breach"
            elif z_d <= s.base_tolerance_m and R * abs(cfg.psi_rad) <= s.capture_radius_m:
                hit = "capture"
            if base_record is None and z_d <= s.base_tolerance_m:
                base_record = self._terminal_record(prev, t, pd, pa_ground, "defender_base")
                self._event(f"defender reached the base at t = {base_record['t_s']:.2f} s")
                if s.terminal == "defender_base" and hit is None:
                    hit = "defender_base"
            if hit is None and t >= s.max_game_time_s:
                hit = "timeout"
            if hit is not None:
                rec = (
                    base_record
                    if hit == "defender_base"
                    else self._terminal_record(prev, t, pd, pa_ground, hit)
                )
                self.stats.wall_end_s = time.monotonic()
                self.stats.t_game_s = t
                rec["defender_base"] = base_record
                winner = {"breach": "intruder", "capture": "defender", "defender_base": "defender"}.get(hit)
                self._event(f"terminal event: {hit} at t = {rec['t_s']:.2f} s ({winner or 'no'} winner)")
                return rec
            # --- decide and command
            t_sent, dcmd, acmd, d_pos, a_pos = self.decide_and_send(t, pd, pa)
            newer = max(dl.rx_mono_s, al.rx_mono_s)
            self.stats.ticks += 1
            self.stats.latency_us.append((t_sent - newer) * 1e6)
            self.stats.state_age_ms.append((t_sent - min(dl.rx_mono_s, al.rx_mono_s)) * 1e3)
            self.stats.skew_ms.append(abs(dl.t_vehicle_s - al.t_vehicle_s) * 1e3)
            self.rec.tick(
                t,
                self.stats.ticks,
                {
                    "defender_pos_g_m": pd,
                    "intruder_pos_g_m": pa,
                    "defender_vel_g_mps": self.d.frame.ned_vel_to_game(dl.vel_ned_mps)
                    if self.d.frame
                    else None,
                    "intruder_vel_g_mps": self.a.frame.ned_vel_to_game(al.vel_ned_mps)
                    if self.a.frame
                    else None,
                    "defender_quat_wxyz": self.d.link.attitude_q,
                    "defender_cmd_g_m": d_pos,
                    "intruder_cmd_g_m": a_pos,
                    "aim_defender_g_m": dcmd.aim_g_m,
                    "aim_intruder_g_m": acmd.aim_g_m,
                    "latency_us": self.stats.latency_us[-1],
                    "state_age_ms": self.stats.state_age_ms[-1],
                    "defender_mode": self.d.link.mode_name,
                    "intruder_mode": self.a.link.mode_name,
                },
            )
            prev = (t, pd, pa_ground)
            self.stats.t_game_s = t

    def decide_and_send(
        self, t: float, pd: FloatArray, pa: FloatArray
    ) -> tuple[float, Command, Command, FloatArray, FloatArray]:
        """One decision of both players on the paired states, and the setpoints sent (returns send time)."""
        s = self.s
        R = s.R_m
        pa_ground = np.array([pa[0], pa[1], 0.0])
        obs = Observation(t, pd, pa_ground)
        dcmd = self.defender_strategy.decide(obs)
        acmd = self.intruder_strategy.decide(obs)
        d_pos = dcmd.pos_g_m
        a_pos = acmd.pos_g_m.copy()
        if self.a.is_air:
            a_pos[2] = s.intruder_altitude_m
        if s.command_mode == "velocity":
            # Velocity setpoints at the players' speeds toward their segment ends, plus a proportional
            # pull back onto the hemisphere (defender) or the ground / flight level (intruder): the
            # speed is the scenario's, whatever the vehicle's position-controller gains.
            rho = max(math.sqrt(float(pd[0] * pd[0] + pd[1] * pd[1] + pd[2] * pd[2])), 1e-9)
            d_vel = dcmd.vel_g_mps + (RADIAL_GAIN_PER_S * (R - rho) / rho) * pd
            a_vel = acmd.vel_g_mps.copy()
            a_vel[2] = RADIAL_GAIN_PER_S * (a_pos[2] - float(pa[2])) if self.a.is_air else 0.0
            self._check_fence("defender", d_pos)
            self._check_fence("intruder", a_pos)
            self.send_velocity(self.d, d_vel)
            t_sent = self.send_velocity(self.a, a_vel)
        else:
            self.send_setpoint(self.d, d_pos)
            t_sent = self.send_setpoint(self.a, a_pos)
        return t_sent, dcmd, acmd, d_pos, a_pos

    def _terminal_record(
        self,
        prev: tuple[float, FloatArray, FloatArray] | None,
        t: float,
        pd: FloatArray,
        pa: FloatArray,
        event: str,
    ) -> dict[str, Any]:
        """Both positions at the event, linearly interpolated to the crossing inside the last tick."""
        frac = 1.0
        if prev is not None and event in ("breach", "defender_base"):
            tp, pdp, pap = prev
            if event == "breach":
                before, after = math.hypot(*pap[:2]) - self.s.R_m, math.hypot(*pa[:2]) - self.s.R_m
            else:
                before, after = pdp[2] - self.s.base_tolerance_m, pd[2] - self.s.base_tolerance_m
            if before > 0 >= after and before != after:
                frac = before / (before - after)
            pd = pdp + frac * (pd - pdp)
            pa = pap + frac * (pa - pap)
            t = tp + frac * (t - tp)
        return {"event": event, "t_s": t, "defender_pos_g_m": pd, "intruder_pos_g_m": pa}

    def hold_both(self) -> None:
        """Put both vehicles into a safe hold (best effort; errors are logged, not raised)."""
        for agent in (self.d, self.a):
            link = agent.link
            try:
                if link.local is not None and agent.frame is not None:
                    here = self.pos_g(agent)
                    agent.link.send_local_setpoint(agent.frame.game_to_ned(here), np.zeros(3))
                link.set_mode(self._hold_mode(link), timeout_s=2.0, pump=self.step if self.lockstep else None)
                self._event(f"{agent.role}: holding in {link.mode_name}")
            except Exception as exc:
                self._event(f"{agent.role}: could not switch to hold: {exc}")

    # ----------------------------------------------------------------- everything
    def run(self) -> dict[str, Any]:
        """Connect, start, play, hold; always returns a result (with ``error`` if it did not finish)."""
        result: dict[str, Any] = {"scenario": scenario_dict(self.s), "lockstep": self.lockstep}
        terminal: dict[str, Any] | None = None
        try:
            self.connect()
            self.bring_to_start()
            if self.s.command_mode == "carrot" and self.s.limit_speed:
                self.apply_speed_limits()
            terminal = self.play()
        except KeyboardInterrupt:
            result["error"] = "interrupted (Ctrl-C): both vehicles put into hold"
            result["terminal_event"] = "interrupted"
        except (LinkError, FenceError, GameAbortedError) as exc:
            result["error"] = str(exc)
            result["terminal_event"] = "link_lost" if isinstance(exc, LinkLostError) else "aborted"
        finally:
            if not self.stats.wall_end_s:
                self.stats.wall_end_s = time.monotonic()
            if self.d.link.heartbeat is not None or self.a.link.heartbeat is not None:
                with contextlib.suppress(KeyboardInterrupt):
                    self.hold_both()
        outcome = self.metrics(terminal)
        if "terminal_event" in result:  # interrupted / link lost / aborted: keep the reason
            outcome.pop("terminal_event", None)
        result.update(outcome)
        result["events"] = self.events
        return result

    def metrics(self, terminal: dict[str, Any] | None) -> dict[str, Any]:
        """The result JSON's outcome part, with the first-order game's prediction beside it."""
        R = self.s.R_m
        out: dict[str, Any] = {"R": R, "loop": self.stats.summary()}
        fo = first_order_reference(self.s)
        out["first_order"] = fo
        if terminal is None:
            out.update({"winner": None, "t_final_s": None, "l_d_over_R": None, "l_s_over_R": None})
            out.setdefault("terminal_event", "aborted")
            return out
        event = terminal["event"]
        pd, pa = terminal["defender_pos_g_m"], terminal["intruder_pos_g_m"]
        winner = {"breach": "intruder", "capture": "defender", "defender_base": "defender"}.get(event)
        ld = l_d_over_R(pd, pa) if event == "breach" else None
        ls = None
        if winner == "defender":
            at = terminal if self.s.l_s_event == event else None
            if self.s.l_s_event == "defender_base" and terminal.get("defender_base"):
                at = terminal["defender_base"]
            if at is not None:
                ls = l_s_over_R(at["defender_pos_g_m"], at["intruder_pos_g_m"], R)
        out.update(
            {
                "winner": winner,
                "terminal_event": event,
                "t_final_s": terminal["t_s"],
                "l_d_over_R": ld,
                "l_s_over_R": ls,
                "defender_final_g_m": [float(v) for v in pd],
                "intruder_final_g_m": [float(v) for v in pa],
            }
        )
        base = terminal.get("defender_base")
        if base is not None:
            out["defender_base"] = {
                "t_s": base["t_s"],
                "defender_g_m": [float(v) for v in base["defender_pos_g_m"]],
                "intruder_g_m": [float(v) for v in base["intruder_pos_g_m"]],
            }
        return out


def scenario_dict(s: Scenario) -> dict[str, Any]:
    """The scenario as plain JSON values."""
    d = asdict(s)
    d.pop("extra", None)
    d["center"] = list(s.center)
    return d


def first_order_game(s: Scenario, *, record: bool = False) -> PointGameResult:
    """The scenario's game as point particles under perfect control, with the scenario's strategies."""
    cfg = PointGameConfig(
        R=s.R_m,
        psi0=s.psi0_rad,
        phi0=s.phi0_rad,
        r0=s.r0_m,
        v_D=s.defender_speed_mps,
        v_A=s.intruder_speed_mps,
        nu=s.nu,
        dt_s=min(s.dt_s, 0.05),
        end_on_defender_base=s.terminal == "defender_base",
        l_s_event=s.l_s_event,
    )
    params = GameParams(
        R=s.R_m,
        nu=s.nu,
        dl=cfg.v_D * cfg.dt_s,
        dl_prime=cfg.v_A * cfg.dt_s,
        v_D=cfg.v_D,
        v_A=cfg.v_A,
        defender_step="arc",
    )
    return play_point_game(
        cfg,
        make_strategy("defender", s.defender_strategy, params),
        make_strategy("intruder", s.intruder_strategy, params),
        record=record,
    )


def first_order_reference(s: Scenario) -> dict[str, Any]:
    """The same game as point particles under perfect control (the theory the run is compared with)."""
    res = first_order_game(s)
    return {
        "winner": res.winner,
        "terminal_event": res.terminal_event,
        "t_final_s": res.t_final_s,
        "l_d_over_R": res.l_d_over_R,
        "l_s_over_R": res.l_s_over_R,
    }
