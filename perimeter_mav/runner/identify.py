"""Flying the identification program (:mod:`perimeter_mav.identify`) on one air vehicle over MAVLink.

The experiment goes through the same path the game does: the vehicle's
:class:`~perimeter_mav.link.profiles.AutopilotProfile` decides the start (ArduPilot: GUIDED, arm,
NAV_TAKEOFF, no setpoint during the climb; PX4: setpoints streaming, OFFBOARD, arm, take off on the
setpoint) and the setpoint form of the game's velocity commands (``velocity``: velocity only, ArduPilot;
``position_velocity``: a reference advancing at the commanded velocity with the velocity as feed-forward,
within 1 m of the vehicle, PX4), at the game's loop rate. Lockstep (``perimeter-sim --lockstep``): the
driver owns time, one advance per tick, exactly once. Realtime: the loop ticks on its own clock at the
vehicle's rate (its speed-up, from TIMESYNC), and each command is stamped with the vehicle's clock estimate
when it was sent, so the fitted delay includes the link and the loop's own latency.

After the program the vehicle brakes (zero velocity / the reference held), goes into its hold mode and,
unless asked not to, lands (ArduPilot LAND, PX4 AUTO.LAND) and is seen on the ground. Any error or Ctrl-C on
the way: hold mode first, then the error.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.closedloop import ClosedLoopModel
from perimeter_mav.identify import FitResult, Record, Segment, command_at, excitation, program_duration_s
from perimeter_mav.link.errors import LinkError
from perimeter_mav.link.profiles import AutopilotProfile
from perimeter_mav.link.vehicle_link import Message, VehicleLink
from perimeter_mav.mavwire import mavlink2 as M
from perimeter_mav.runner.mux import Stream
from perimeter_mav.runner.session import SessionError, VehicleSession, hold_all, run_alone, wait_ready
from perimeter_mav.runner.stillness import PositionStillness
from perimeter_mav.runner.ticker import EventLog, Ticker
from perimeter_mav.runner.timebase import TimebaseFactory

if TYPE_CHECKING:
    from perimeter_mav.runner.firmware import FirmwareVehicle

FloatArray = NDArray[np.float64]

LEASH_M = 1.0  # position_velocity form: the reference never runs farther ahead than this
SETTLE_SPEED_MPS = 0.1
BRAKE_S = 2.0


class IdentifyError(RuntimeError):
    """The identification flight could not be flown to its end; says why."""


@dataclass(frozen=True, slots=True)
class IdentifyConfig:
    """How the identification is flown. m/s, m (above the takeoff point), Hz, s."""

    speed_mps: float = 1.0
    altitude_m: float = 8.0
    rate_hz: float = 20.0
    turn_radius_m: float = 3.0
    climb: bool = True
    land: bool = True
    ready_timeout_s: float = 120.0
    start_timeout_s: float = 120.0
    #: how long the hover must be still before the program (s): a longer stillness waits out a wandering
    #: hover (PX4 SIH's estimator: docs/runner.md, "Identifying a vehicle"), within ``start_timeout_s``
    settle_s: float = 1.0

    def __post_init__(self) -> None:
        """Validate, naming the field."""
        for name, lo, hi in (
            ("speed_mps", 0.05, 10.0),
            ("altitude_m", 1.5, 500.0),
            ("rate_hz", 1.0, 100.0),
            ("turn_radius_m", 0.5, 1000.0),
            ("ready_timeout_s", 1.0, 3600.0),
            ("start_timeout_s", 1.0, 3600.0),
            ("settle_s", 0.1, 600.0),
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} = {v!r}: accepted [{lo:g}, {hi:g}]")

    @property
    def dt_s(self) -> float:
        """Loop period."""
        return 1.0 / self.rate_hz


@dataclass(slots=True)
class IdentifyRun:
    """The flight's record and what was flown."""

    record: Record
    profile: str
    setpoint_form: str
    lockstep: bool
    events: list[str] = field(default_factory=list)
    clock_rate: float | None = None
    timesync_rtt_ms: float | None = None
    landed: bool | None = None


class IdentifyRunner:
    """Flies the program on one vehicle (see the module docstring)."""

    def __init__(
        self,
        link: VehicleLink,
        config: IdentifyConfig | None = None,
        *,
        lockstep: bool = False,
        log: Callable[[str], None] = print,
        timebase: TimebaseFactory | None = None,
    ) -> None:
        """Nothing is sent before :meth:`run`; ``timebase`` as for the game runner (real firmware in lockstep)."""
        self.link = link
        self.cfg = config or IdentifyConfig()
        self.ticker = ticker = Ticker([link], lockstep=lockstep, period_s=self.cfg.dt_s, timebase=timebase)
        self.lockstep = ticker.lockstep
        self.events = EventLog(lambda: ticker.sim_time_s, log=log)
        self.session = VehicleSession(
            "vehicle", link, ticker, self.events, is_air=None, say_statustexts=False
        )
        self._states: list[tuple[float, FloatArray, FloatArray]] = []
        link.on_message = self._on_message

    # ----------------------------------------------------------------- plumbing
    @property
    def sim_time_s(self) -> float:
        """The run's time (sim time in lockstep)."""
        return self.ticker.sim_time_s

    def _event(self, text: str) -> None:
        self.events(text)

    def _on_message(self, msg: Message) -> None:
        if msg.get_type() != "LOCAL_POSITION_NED":
            return
        t = msg.time_boot_ms / 1000.0
        if self._states and t <= self._states[-1][0]:
            return  # repeated or reordered
        vals = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        if all(math.isfinite(v) for v in vals):
            self._states.append((t, np.array(vals[:3], dtype=float), np.array(vals[3:], dtype=float)))

    @property
    def p(self) -> AutopilotProfile:
        """The vehicle's profile (known after connect)."""
        return self.session.profile

    def _stream(self, pos_ned_m: FloatArray | None, vel_ned_mps: FloatArray | None) -> None:
        """Hold this setpoint (local NED) from now on: sent every step (and while a command waits)."""
        self.ticker.mux.streams["vehicle"] = partial(self.link.send_local_setpoint, pos_ned_m, vel_ned_mps)

    def _send_now(self) -> None:
        send = self.ticker.mux.streams.get("vehicle")
        if send is not None:
            send()

    def step(self) -> None:
        """One loop period: a lockstep advance (exactly once), or one period of the loop's own clock."""
        self.ticker.step()

    def vehicle_now_s(self) -> float:
        """The vehicle's clock now: lockstep exact; realtime from TIMESYNC (else the newest state's age)."""
        return self.ticker.timebase.vehicle_now_s(self.link)

    def _wait(self, achieved: Callable[[], bool], timeout_s: float, what: str) -> None:
        if not run_alone(self.ticker, self.session.within(achieved, timeout_s)):
            raise IdentifyError(f"{what} not within {timeout_s:g} s")

    # ----------------------------------------------------------------- phases
    def connect(self) -> None:
        """Heartbeat, profile, telemetry rates, clock."""
        self.ticker.sync()
        self.session.connect()
        if not self.p.is_air:
            raise IdentifyError(f"{self.link.endpoint} is a {self.p.key}: identify flies air vehicles only")
        rate = (
            self.cfg.rate_hz
            if self.ticker.timebase.streams_aligned
            else min(max(2.0 * self.cfg.rate_hz, 50.0), self.p.max_stream_hz)
        )
        self.session.request_streams(rate, attitude=False, origin=False)

    def wait_ready(self) -> None:
        """Until the autopilot is ready to arm for READY_HOLD_S in a row (progress every 5 s)."""
        wait_ready(
            self.ticker,
            self.events,
            [self.session],
            self.cfg.ready_timeout_s,
            need_origin=False,
            need_timesync=not self.lockstep,
        )

    def _pos(self) -> FloatArray:
        local = self.link.local
        assert local is not None
        return local.pos_ned_m.copy()

    def take_off(self) -> FloatArray:
        """Guided mode, arm, climb to the altitude and settle; returns the hover point (NED)."""
        ground = self._pos()
        alt = self.cfg.altitude_m
        hover = np.array([ground[0], ground[1], ground[2] - alt])

        def hold_ground() -> Stream:
            return partial(self.link.send_local_setpoint, ground.copy(), None)

        run_alone(self.ticker, self.session.prepare(hold_ground, alt))
        if self.p.takeoff != "command":
            self._stream(hover.copy(), None)  # PX4: the takeoff is the setpoint above
        self._event(f"climbing to {alt:g} m")
        self._wait(
            lambda: float(self._pos()[2]) <= hover[2] + max(0.3, 0.05 * alt),
            self.cfg.start_timeout_s,
            f"the climb to {alt:g} m",
        )
        self._stream(hover.copy(), None)
        settle = self.cfg.settle_s
        self._wait(
            self._settled(hover, settle),
            self.cfg.start_timeout_s,
            f"settling at the hover point (still for {settle:g} s)",
        )
        self._event(f"hovering at {np.round(hover, 2).tolist()} (NED), still for {settle:g} s")
        return hover

    def _settled(self, hover: FloatArray, settle_s: float) -> Callable[[], bool]:
        """Within 0.3 m of the hover point and still for ``settle_s``.

        Still by the reported velocity or, where the velocity estimate is noisy (PX4 SIH's spikes above 0.1
        m/s while it hovers), by the positions of that span, as the game runner judges its start.
        """
        t_calm: list[float] = []
        stillness = PositionStillness(settle_s, SETTLE_SPEED_MPS)
        link = self.link

        def settled() -> bool:
            local = link.local
            assert local is not None
            now = self.sim_time_s
            inside = float(np.linalg.norm(local.pos_ned_m - hover)) < 0.3
            calm = inside and float(np.linalg.norm(local.vel_ned_mps)) < SETTLE_SPEED_MPS
            if not calm:
                t_calm.clear()
            elif not t_calm:
                t_calm.append(now)
            still = stillness.still(now, (local.pos_ned_m.copy(),), inside)
            return (bool(t_calm) and now - t_calm[0] >= settle_s) or still

        return settled

    def fly_program(self, hover: FloatArray, segments: list[Segment]) -> Record:
        """The excitation, one command per tick in the profile's setpoint form; the record."""
        dt = self.cfg.dt_s
        duration = program_duration_s(segments)
        self._states.clear()
        t_cmd: list[float] = []
        cmds: list[FloatArray] = []
        segs: list[int] = []
        ref = hover.copy()
        k = 0
        self._event(f"identification program: {len(segments)} segments, {duration:.1f} s")
        while True:
            u, i = command_at(segments, k * dt)
            if i >= len(segments):
                break
            if self.p.setpoint_form == "velocity":
                self._stream(None, u)
            else:
                ref = ref + u * dt
                off = ref - self._pos()
                dist = float(np.linalg.norm(off))
                if dist > LEASH_M:
                    ref = self._pos() + off * (LEASH_M / dist)
                self._stream(ref.copy(), u)
            self._send_now()
            # the vehicle's clock as TIMESYNC estimates it; a new estimate may step it back by a few ms, and
            # a command cannot have been sent before the one sent ahead of it
            t_cmd.append(max(self.vehicle_now_s(), t_cmd[-1]) if t_cmd else self.vehicle_now_s())
            cmds.append(u)
            segs.append(i)
            self.step()
            k += 1
        if self.p.setpoint_form == "velocity":
            self._stream(None, np.zeros(3))
        else:
            self._stream(self._pos(), np.zeros(3))
        t_end = self.sim_time_s + BRAKE_S
        while self.sim_time_s < t_end:
            self.step()  # the last states of the program come in
        return self._record(t_cmd, cmds, segs, segments)

    def _record(
        self, t_cmd: list[float], cmds: list[FloatArray], segs: list[int], segments: list[Segment]
    ) -> Record:
        st = [s for s in self._states if s[0] >= t_cmd[0] - 1.0]
        return Record(
            np.asarray(t_cmd, dtype=float),
            np.asarray(cmds, dtype=float).reshape(-1, 3),
            np.asarray(segs, dtype=np.int64),
            np.array([s[0] for s in st]),
            np.array([s[2] for s in st]).reshape(-1, 3),
            np.array([s[1] for s in st]).reshape(-1, 3),
            tuple(seg.kind for seg in segments),
        )

    def hold(self) -> None:
        """Into the hold mode (best effort: a failure is logged)."""
        hold_all(self.ticker, [self.session])

    def land(self) -> bool:
        """Land and wait until the vehicle is on the ground or disarmed; True if it was seen there."""
        link = self.link
        mode = self.p.land_mode
        try:
            link.send_set_mode(mode)
            alt = float(-self._pos()[2]) if link.local is not None else self.cfg.altitude_m
            self._wait(
                lambda: (not link.armed) or link.landed_state == M.MAV_LANDED_STATE_ON_GROUND,
                alt / 0.3 + 30.0,
                "landing",
            )
            self._event(f"landed ({'disarmed' if not link.armed else 'on the ground'})")
            return True
        except (IdentifyError, LinkError) as exc:
            self._event(f"landing not confirmed: {exc}")
            return False

    def run(self) -> IdentifyRun:
        """Connect, take off, fly the program, hold, land; the record (raises IdentifyError / LinkError)."""
        segments = excitation(self.cfg.speed_mps, turn_radius_m=self.cfg.turn_radius_m, climb=self.cfg.climb)
        try:
            self.connect()
            try:
                self.wait_ready()
                hover = self.take_off()
                record = self.fly_program(hover, segments)
            except BaseException:
                if self.link.armed:
                    with contextlib.suppress(BaseException):
                        self.hold()
                raise
        except SessionError as exc:
            raise IdentifyError(str(exc)) from None
        self.hold()
        landed = self.land() if self.cfg.land else None
        sync = self.link.clock_sync
        rtt = sync.rtt_s
        return IdentifyRun(
            record=record,
            profile=self.p.key,
            setpoint_form=self.p.setpoint_form,
            lockstep=self.lockstep,
            events=[EventLog.line(e) for e in self.events.events],
            clock_rate=sync.rate() if sync.ready and not self.lockstep else None,
            timesync_rtt_ms=None if rtt is None or self.lockstep else rtt * 1e3,
            landed=landed,
        )


def identify_on(
    url: str,
    config: IdentifyConfig | None = None,
    *,
    lockstep: bool = False,
    log: Callable[[str], None] = print,
    signing_key: str | None = None,
    firmware: FirmwareVehicle | None = None,
) -> IdentifyRun:
    """Connect to the vehicle at ``url`` and fly the identification; the links are always closed.

    ``firmware``: the vehicle is real firmware on perimeter-sim's physics (``url`` is its firmware's):
    the flight runs in lockstep through its physics process's clock link.
    """
    link = VehicleLink(url, name="vehicle", signing_key=signing_key)
    clock_links: list[VehicleLink] = []
    try:
        timebase = None
        if firmware is not None:
            from perimeter_mav.runner.firmware import firmware_timebase

            timebase = firmware_timebase([firmware], clock_links)
        return IdentifyRunner(link, config, lockstep=lockstep, log=log, timebase=timebase).run()
    finally:
        link.close()
        for clock in clock_links:
            clock.close()


def scenario_snippet(model: ClosedLoopModel) -> str:
    """The ``[defender]`` keys of a scenario that make the ``predictive`` strategy plan on ``model``."""
    lines = [f"model_lag_s = {model.lag_s:.4f}", f"model_delay_s = {model.delay_s:.4f}"]
    if model.accel_max_mps2 is not None:
        lines.append(f"model_accel_max_mps2 = {model.accel_max_mps2:.3f}")
    if model.jerk_max_mps3 is not None:
        lines.append(f"model_jerk_max_mps3 = {model.jerk_max_mps3:.3f}")
    return "\n".join(lines)


def identify_report(
    run: IdentifyRun, result: FitResult, config: IdentifyConfig, *, url: str, source: str
) -> dict[str, Any]:
    """The identify JSON (docs/runner.md, "Identifying a vehicle": every key) with ``summary`` lines."""
    m, e, lin = result.model, result.error, result.linear_error

    def lim(v: float | None, unit: str) -> str:
        return "none" if v is None else f"{v:.3g} {unit}"

    summary = [
        f"model: delay {m.delay_s * 1e3:.1f} ms, lag {m.lag_s * 1e3:.1f} ms, acceleration limit "
        f"{lim(m.accel_max_mps2, 'm/s^2')}, jerk limit {lim(m.jerk_max_mps3, 'm/s^3')} "
        f"(horizon delay + lag = {m.horizon_s * 1e3:.0f} ms)",
        f"fit error: RMS {e.rms_mps:.4f} m/s, max {e.max_mps:.3f} m/s, fit {e.fit_percent:.1f} % over "
        f"{e.samples} samples",
    ]
    summary += [
        f"  {kind}: RMS {fe.rms_mps:.4f} m/s"
        + ("" if not math.isfinite(fe.fit_percent) else f", fit {fe.fit_percent:.1f} %")
        for kind, fe in result.per_kind.items()
    ]
    summary.append(
        f"linear model (no limits): delay {result.linear_model.delay_s * 1e3:.1f} ms, lag "
        f"{result.linear_model.lag_s * 1e3:.1f} ms, RMS {lin.rms_mps:.4f} m/s, fit {lin.fit_percent:.1f} %"
    )
    summary.append("scenario keys ([defender]) for the predictive strategy:")
    summary += ["  " + line for line in scenario_snippet(m).splitlines()]
    segments = excitation(config.speed_mps, turn_radius_m=config.turn_radius_m, climb=config.climb)
    return {
        "vehicle": {
            "url": url,
            "source": source,
            "profile": run.profile,
            "setpoint_form": run.setpoint_form,
            "lockstep": run.lockstep,
            "clock_rate": run.clock_rate,
            "timesync_rtt_ms": run.timesync_rtt_ms,
            "landed": run.landed,
        },
        "experiment": {
            "speed_mps": config.speed_mps,
            "altitude_m": config.altitude_m,
            "rate_hz": config.rate_hz,
            "turn_radius_m": config.turn_radius_m,
            "climb": config.climb,
            "settle_s": config.settle_s,
            "duration_s": program_duration_s(segments),
            "segments": [{"name": s.name, "kind": s.kind, "duration_s": s.duration_s} for s in segments],
        },
        **result.to_json(),
        "scenario_toml": scenario_snippet(m),
        "summary": summary,
        "events": run.events,
        "data": run.record.to_json(),
    }
