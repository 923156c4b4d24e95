"""How time passes in a run: lockstep (the runner drives the vehicles' clocks) or realtime, behind one protocol.

A :class:`Timebase` lets one loop period pass on every vehicle of a run, knows the run's sim time and the
age of a vehicle's newest state on that vehicle's own clock.

- :class:`LockstepTimebase`: the runner owns time through a
  :class:`~perimeter_mav.link.lockstep.LockstepDriver` (exactly once over a lossy link). Each period every
  vehicle advances by the loop period; a game decides as soon as every position stamped at the end of the
  period is in (``fresh_states``), and the tick's setpoints ride in the next period's advance
  (:meth:`LockstepTimebase.begin_next`), so they apply at the same sim instant on every vehicle.
- :class:`RealtimeTimebase`: the loop's period passes on its own clock, which runs at the vehicles' rate
  (their speed-up, estimated from TIMESYNC); a game then decides as soon as every vehicle's first state
  since that clock edge is in (``fresh_states``), so it decides on states that are a fraction of a
  millisecond old instead of up to a stream period (deciding on the clock edge, the newest state's age is
  uniform over the stream period). The next edge is one period after this one, not after the decision:
  the loop keeps its rate. A vehicle whose state does not come within a period is decided on with what
  there is (the degraded case). A state's age is measured on the vehicle's own clock.
- :class:`FirmwareLockstepTimebase`: real firmware (ArduPilot, PX4 SITL) on perimeter-sim's physics
  (``perimeter-sim --physics-for``): the runner's links go to the firmware for commands and telemetry, and a
  clock link to each physics process carries the advances; each advance becomes that much of the
  firmware's clock. A command waits while time passes (the firmware answers in its own time).
"""

from __future__ import annotations

import os
import select
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from perimeter_mav.link.errors import LinkError
from perimeter_mav.link.lockstep import LockstepDriver
from perimeter_mav.link.vehicle_link import LocalState, VehicleLink
from perimeter_mav.runner.mux import LinkMux

# lockstep: busy-poll this long for the fresh states before blocking in select -- only where there are cores
# to spare: with fewer than four, the runner's spin takes the core a vehicle needs to compute those states
# (2 cores: runner CPU 2.8-3.3 ms per tick spinning, 1.45 ms not; the game 14-15x real time against 18-19x)
LOCKSTEP_SPIN_S = 0.002 if (os.cpu_count() or 1) >= 4 else 0.0
POLL_S = 0.005  # the longest single wait inside a period (the loop stays responsive)
SLIP_S = 0.5  # realtime: a loop this far behind its clock slips instead of bursting to catch up


def _age_at(vehicle_now_s: float, link: VehicleLink) -> float:
    """Age of the link's newest state when its vehicle's clock reads ``vehicle_now_s`` (never negative)."""
    local = link.local
    assert local is not None
    return max(vehicle_now_s - local.t_vehicle_s, 0.0)


class Timebase(Protocol):
    """Time passing in a run (see the module docstring)."""

    lockstep: bool
    sim_time_s: float  # the run's time: sim time in lockstep, the loop's clock in realtime
    #: the vehicles' streams are stamped at the end of each period (perimeter-sim in lockstep): positions at
    #: the loop rate suffice; otherwise they are asked for faster, so that a fresh one is always near
    streams_aligned: bool
    #: a command's answer needs time to pass (real firmware in lockstep): its wait advances the clock
    commands_take_time: bool

    def sync(self) -> None:
        """Before the first period: learn each vehicle's time (nothing to learn in realtime)."""

    def wait_period(self, *, fresh_states: bool = False) -> None:
        """Let one loop period pass (lockstep: ``fresh_states`` returns once every state of its end is in)."""
        ...

    def begin_next(self) -> float | None:
        """Lockstep: ask for the next period now (the tick's setpoints go with it); the time it left."""
        ...

    def resume_period(self, *, fresh_states: bool = False) -> None:
        """Finish a period whose wait was cut short by a vehicle leaving the run (see :meth:`retire`)."""
        ...

    def retire(self, link: VehicleLink) -> None:
        """Time no longer waits for ``link``'s vehicle (it left the run)."""
        ...

    def vehicle_now_s(self, link: VehicleLink) -> float:
        """The link's vehicle clock now (s of its boot time)."""
        ...

    def state_age_s(self, link: VehicleLink) -> float:
        """Age of the link's newest state, on its vehicle's clock."""
        ...

    def heartbeat_clock_s(self) -> float:
        """The clock our 1 Hz heartbeats go by (sim time in lockstep, the wall clock in realtime)."""
        ...

    @property
    def repeats(self) -> int:
        """Lockstep advances asked again so far (0 in realtime)."""
        ...


class LockstepTimebase:
    """The vehicles' clocks driven by the runner, exactly once (see the module docstring)."""

    lockstep = True
    streams_aligned = True
    commands_take_time = False

    def __init__(
        self, links: Sequence[VehicleLink], mux: LinkMux, period_s: float, *, spin_s: float = LOCKSTEP_SPIN_S
    ) -> None:
        """``period_s`` is rounded to whole milliseconds, the lockstep advance's unit."""
        self.links = tuple(links)
        self.driver = LockstepDriver(self.links)
        self.mux = mux
        self.dt_ms = round(period_s * 1000.0)
        self.spin_s = spin_s
        self.sim_time_s = 0.0
        self._begun = False  # the advance of the coming period has been asked for already
        self._repeats = 0  # the driver's repeats when the last advance was asked

    @property
    def repeats(self) -> int:
        """Advances asked again (lost request or ACK, incomplete interval), as of the last advance asked."""
        return self._repeats

    def sync(self) -> None:
        """Learn each vehicle's sim time (before the first period)."""
        self.driver.sync()

    def begin_next(self) -> float:
        """Ask every vehicle for the next period (with the position targets sent since); returns when."""
        driver = self.driver
        while driver.in_flight:  # the previous interval must be whole before time moves on
            if not driver.poll(read=False):
                self.mux.wait_any(POLL_S)
        self._repeats = driver.repeats
        driver.begin(self.dt_ms)
        self._begun = True
        return time.monotonic()

    def wait_period(self, *, fresh_states: bool = False) -> None:
        """One period on every vehicle; with ``fresh_states``, back as soon as every end-of-period state is in.

        Otherwise back once the whole period's telemetry is in.
        """
        if not self._begun:
            self.begin_next()
        self._begun = False
        self.resume_period(fresh_states=fresh_states)

    def retire(self, link: VehicleLink) -> None:
        """Stop driving ``link``'s vehicle; the period in flight goes on for the others."""
        self.driver.drop(link)
        self.links = tuple(other for other in self.links if other is not link)

    def resume_period(self, *, fresh_states: bool = False) -> None:
        """Wait for the period asked for.

        Back once every end-of-period state is in (``fresh_states``), or once the whole period's telemetry is.
        """
        driver = self.driver
        targets_ms = [driver.pending_target_ms(link) or 0 for link in self.links]
        # a state stamped at the end of the period (ms)
        due = [(link, t_ms - 0.5) for link, t_ms in zip(self.links, targets_ms, strict=True)]

        def fresh() -> bool:
            for link, t_ms in due:
                local = link.local
                if local is None or local.t_vehicle_s * 1000.0 < t_ms:
                    return False
            return True

        spin_until = time.monotonic() + self.spin_s
        while True:
            if fresh_states and fresh():
                break
            if driver.poll(read=False):
                break
            # Poll without sleeping for a moment (a process woken from select decides on cold caches),
            # then block briefly.
            self.mux.wait_any(0.0 if time.monotonic() < spin_until else POLL_S, until_position=fresh_states)
        self.sim_time_s = max(self.sim_time_s, min(targets_ms) / 1000.0)

    def vehicle_now_s(self, link: VehicleLink) -> float:
        """The vehicle's sim time after the last completed advance (exact)."""
        return self.driver.t_ms.get(link.name, 0) / 1000.0

    def state_age_s(self, link: VehicleLink) -> float:
        """Age of the newest state at the end of the last completed advance (vehicle time)."""
        return _age_at(self.vehicle_now_s(link), link)

    def heartbeat_clock_s(self) -> float:
        """Sim time."""
        return self.sim_time_s


class RealtimeTimebase:
    """The loop's own clock, at the vehicles' rate (see the module docstring)."""

    lockstep = False
    streams_aligned = False
    commands_take_time = False
    repeats = 0

    def __init__(
        self, links: Sequence[VehicleLink], mux: LinkMux, period_s: float, *, on_wait: Callable[[], None]
    ) -> None:
        """``on_wait`` runs while a period passes (keeps streams and heartbeats flowing)."""
        self.links = tuple(links)
        self.mux = mux
        self.period_s = period_s
        self.on_wait = on_wait
        self.sim_time_s = 0.0
        self.rate = 1.0  # vehicle seconds per wall second
        self._clock_wall_s = time.monotonic()

    def retire(self, link: VehicleLink) -> None:
        """Its clock no longer sets the loop's rate."""
        self.links = tuple(other for other in self.links if other is not link)

    def resume_period(self, *, fresh_states: bool = False) -> None:
        """Nothing to finish: a realtime period passes on the loop's clock."""

    def clock_rate(self) -> float:
        """Vehicle seconds per wall second: the first link's clock rate that TIMESYNC knows, else 1."""
        for link in self.links:
            if link.clock_sync.has_rate:
                return link.clock_sync.rate()
        return 1.0

    def sync(self) -> None:
        """Nothing to learn: realtime vehicles run on their own."""

    def begin_next(self) -> None:
        """Nothing to ask: realtime vehicles run on their own."""
        return None

    def wait_period(self, *, fresh_states: bool = False) -> None:
        """Wait one loop period on the loop's own clock (running at the vehicles' rate).

        ``fresh_states``: then until every vehicle's first state since the clock edge is in (module
        docstring), at most one more period.
        """
        self.rate = self.clock_rate()
        period_wall_s = self.period_s / self.rate
        due = self._clock_wall_s + period_wall_s
        while True:
            now = time.monotonic()
            if now >= due:
                break
            self.mux.wait_any(min(due - now, POLL_S))
            self.on_wait()
        if fresh_states:
            self._wait_fresh(due, due + period_wall_s)
        # sim time by the loop's clock; if the CPU fell far behind, slip instead of bursting
        self.sim_time_s += self.period_s
        self._clock_wall_s = due if now - due < SLIP_S else now

    def _wait_fresh(self, since_s: float, deadline_s: float) -> None:
        """Until every link has a state that arrived at ``since_s`` or later, or ``deadline_s`` (wall clock).

        Decoding stops right after the datagram that carried a position (the rest waits for the next
        read), so the decision is not delayed by the telemetry queued behind it.
        """
        links = self.links
        while True:
            for link in links:
                local = link.local
                if local is None or local.rx_mono_s < since_s:
                    break
            else:
                return
            now = time.monotonic()
            if now >= deadline_s:
                return
            self.mux.wait_any(min(deadline_s - now, POLL_S), until_position=True)

    def vehicle_now_s(self, link: VehicleLink) -> float:
        """The vehicle's clock from TIMESYNC; before an answer, its newest state aged here at the clock rate."""
        vehicle_now = link.vehicle_time_s()
        if vehicle_now is not None:
            return vehicle_now
        local = link.local
        assert local is not None
        return local.t_vehicle_s + (time.monotonic() - local.rx_mono_s) * self.rate

    def state_age_s(self, link: VehicleLink) -> float:
        """Vehicle clock now (TIMESYNC) minus the state's stamp; without TIMESYNC, its age here at the rate."""
        local = link.local
        assert local is not None
        vehicle_now = link.vehicle_time_s()
        if vehicle_now is not None:
            return max(vehicle_now - local.t_vehicle_s, 0.0)
        return (time.monotonic() - local.rx_mono_s) * self.rate

    def heartbeat_clock_s(self) -> float:
        """The wall clock."""
        return time.monotonic()


#: a timebase for a run's links: ``factory(links, mux, period_s)`` (the Ticker makes it; None: its default)
TimebaseFactory = Callable[[Sequence[VehicleLink], LinkMux, float], Timebase]

BARRIER_BOOT_S = 0.05  # PX4 answers TIMESYNC only once its MAVLink runs: until the first answer, a short wait
BARRIER_TIMEOUT_S = 0.5  # after it, an input barrier unanswered this long is given up (and counted)


@dataclass(frozen=True, slots=True)
class PhysicsClock:
    """A firmware vehicle's clock: the link to its physics process and how the runner observes the vehicle.

    ``barrier``: before each advance, a TIMESYNC round trip to the firmware on its link, so the commands
    and setpoints sent are taken in before its clock moves (PX4 reads MAVLink on wall-clock time; ArduPilot
    reads it only at its own IO ticks, in simulated time, and needs none). ``truth``: the vehicle's position
    and velocity from the physics' ground truth at the end of each advance (in the firmware's local frame),
    not from the firmware's estimate.
    """

    link: VehicleLink
    barrier: bool = False
    truth: bool = False


class FirmwareLockstepTimebase:
    """Real firmware in lockstep through its physics processes (see the module docstring).

    ``links`` are the firmware links (commands, telemetry), ``clocks`` their physics processes' clock links
    in the same order. Each period every physics process advances its firmware by the period (exactly once,
    :class:`~perimeter_mav.link.lockstep.LockstepDriver` over the clock links); when every one has
    answered, the firmware has finished that time (ArduPilot: its frame after the period is held
    unanswered; PX4: its controls for the last step are in) and what it sent is read.
    """

    lockstep = True
    streams_aligned = False
    commands_take_time = True

    def __init__(
        self, links: Sequence[VehicleLink], mux: LinkMux, period_s: float, *, clocks: Sequence[PhysicsClock]
    ) -> None:
        """``period_s`` is rounded to whole milliseconds, the lockstep advance's unit."""
        if len(clocks) != len(links):
            raise ValueError(f"{len(links)} firmware links, {len(clocks)} clock links: one clock per link")
        self.links = tuple(links)
        self.clocks = tuple(clocks)
        self.driver = LockstepDriver([c.link for c in clocks])
        self.mux = mux
        self.dt_ms = round(period_s * 1000.0)
        self.sim_time_s = 0.0
        self.barrier_misses = 0
        self._begun = False
        self._answered: set[str] = set()  # firmware links that have answered a barrier once

    @property
    def repeats(self) -> int:
        """Advances asked again (lost request or ACK, incomplete interval)."""
        return self.driver.repeats

    def sync(self) -> None:
        """Learn each physics process's time (before the first period)."""
        self.driver.sync()

    def begin_next(self, *, barrier: bool = True) -> float:
        """Barriers where asked, then every physics process advanced by a period; returns when.

        ``barrier`` False: no input barrier (a command waits for its answer: the firmware's receiver may be
        inside that command, waiting for its own clock to move, and would not answer the barrier).
        """
        driver = self.driver
        while driver.in_flight:
            if not driver.poll(read=False):
                self._wait_clocks(POLL_S)
        if barrier:
            self._barrier(
                [link for link, clock in zip(self.links, self.clocks, strict=True) if clock.barrier]
            )
        driver.begin(self.dt_ms)
        self._begun = True
        return time.monotonic()

    def _barrier(self, links: list[VehicleLink]) -> None:
        """A TIMESYNC round trip to each firmware, all at once: what was sent before it has been taken in."""
        if not links:
            return
        now = time.monotonic()
        waiting: dict[str, tuple[VehicleLink, int, float]] = {}
        for link in links:
            token = max(time.monotonic_ns(), link.timesync_echo_ns + 1)
            link.send(link.mav.timesync_encode(0, token))
            answered = link.name in self._answered
            waiting[link.name] = (link, token, now + (BARRIER_TIMEOUT_S if answered else BARRIER_BOOT_S))
        while waiting:
            for name, (link, token, deadline) in list(waiting.items()):
                if link.timesync_echo_ns == token:
                    self._answered.add(name)
                    del waiting[name]
                elif time.monotonic() >= deadline:
                    if name in self._answered:
                        self.barrier_misses += 1
                    del waiting[name]
            if waiting:
                self.mux.wait_any(POLL_S)

    def _wait_clocks(self, timeout_s: float) -> None:
        """Wait until a clock link has data (or the timeout), then read the ones that do."""
        fds = {c.link.fileno(): c.link for c in self.clocks}
        ready, _, _ = select.select(list(fds), [], [], timeout_s)
        for fd in ready:
            fds[fd].pump()

    def wait_period(self, *, fresh_states: bool = False, barrier: bool = True) -> None:
        """One period on every firmware: every advance answered, then what the firmware sent is read.

        ``barrier``: as for :meth:`begin_next`, when the period has not been asked for yet.
        """
        if not self._begun:
            self.begin_next(barrier=barrier)
        self._begun = False
        self.resume_period(fresh_states=fresh_states)

    def retire(self, link: VehicleLink) -> None:
        """Stop driving ``link``'s firmware (its physics process); the period in flight goes on for the others."""
        clock = self._clock_of(link)
        self.driver.drop(clock)
        kept = [(fw, c) for fw, c in zip(self.links, self.clocks, strict=True) if fw is not link]
        self.links = tuple(fw for fw, _ in kept)
        self.clocks = tuple(c for _, c in kept)

    def resume_period(self, *, fresh_states: bool = False) -> None:
        """Wait for the period asked for: every advance answered, then what the firmware sent is read."""
        driver = self.driver
        while not driver.poll(read=False):
            self._wait_clocks(POLL_S)
        self.mux.wait_any(0.0)  # the firmware's messages of the period (ArduPilot: all of them are in)
        for link, clock in zip(self.links, self.clocks, strict=True):
            if clock.truth:
                self._observe_truth(link, clock.link)
        self.sim_time_s = min(driver.t_ms.get(c.link.name, 0) for c in self.clocks) / 1000.0

    @staticmethod
    def _observe_truth(link: VehicleLink, clock: VehicleLink) -> None:
        """The vehicle's state from the physics' truth, in the firmware's local frame (once it has one)."""
        truth = clock.local
        if truth is None or clock.origin_geo is None or (link.origin_geo is None and link.home is None):
            return  # before the firmware's EKF origin: its own estimate
        try:
            offset = link.geo_origin().to_ned(*clock.origin_geo)
        except LinkError:
            return
        seq = link.local.seq if link.local is not None else 0
        link.local = LocalState(
            truth.t_vehicle_s,
            np.asarray(truth.pos_ned_m + offset),
            truth.vel_ned_mps.copy(),
            time.monotonic(),
            seq,
        )

    def _clock_of(self, link: VehicleLink) -> VehicleLink:
        for fw, clock in zip(self.links, self.clocks, strict=True):
            if fw is link:
                return clock.link
        raise KeyError(f"{link.name}: not a link of this run")

    def vehicle_now_s(self, link: VehicleLink) -> float:
        """The firmware's time after the last completed advance (its physics process's clock, exact)."""
        return self.driver.t_ms.get(self._clock_of(link).name, 0) / 1000.0

    def state_age_s(self, link: VehicleLink) -> float:
        """Age of the newest state at the end of the last completed advance (the firmware's clock)."""
        return _age_at(self.vehicle_now_s(link), link)

    def heartbeat_clock_s(self) -> float:
        """Sim time (the firmware's failsafes count it)."""
        return self.sim_time_s
