"""Letting time pass for a run: the timebase, the link multiplexer and the supervisor, stepped together.

:class:`Ticker` is what every procedure of a run calls when it needs time to pass (a start procedure waiting
for a heartbeat, the game loop waiting for the next states, an identification flying its program): one
loop period on every vehicle (:mod:`~perimeter_mav.runner.timebase`), then the streams and heartbeats that
must flow (:class:`~perimeter_mav.runner.mux.LinkMux`), then the links' health (realtime) and the
:class:`~perimeter_mav.runner.supervision.Supervisor`'s verdict on the vehicles. :class:`EventLog` is the
run's event log, stamped with the ticker's time.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from typing import Protocol

from perimeter_mav.link.errors import LinkLostError
from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.records import GameEvent, Level
from perimeter_mav.runner.mux import Attachment, LinkMux
from perimeter_mav.runner.supervision import Supervisor
from perimeter_mav.runner.timebase import (
    FirmwareLockstepTimebase,
    LockstepTimebase,
    RealtimeTimebase,
    Timebase,
    TimebaseFactory,
)
from perimeter_mav.telemetry.base import NullRecorder

LOUD_LEVELS = frozenset(("warning", "error", "critical", "alert", "emergency"))


class Ticker:
    """One run's time, links and supervision (see the module docstring)."""

    def __init__(
        self,
        links: Sequence[VehicleLink],
        *,
        lockstep: bool,
        period_s: float,
        attachments: Sequence[Attachment] = (),
        timebase: TimebaseFactory | None = None,
    ) -> None:
        """Nothing is sent until the first :meth:`step` (or the timebase's sync).

        ``timebase`` (optional) makes the run's timebase instead of the default one of ``lockstep``
        (:class:`~perimeter_mav.runner.timebase.FirmwareLockstepTimebase`: real firmware on perimeter-sim's
        physics); ``lockstep`` is then the timebase's.
        """
        self.links = tuple(links)
        self.period_s = period_s
        self.mux = LinkMux(self.links, attachments, period_s=period_s)
        self.supervisor = Supervisor()
        self.timebase: Timebase
        self._waited = True  # the last step's period passed (False: an error cut its wait short)
        if timebase is not None:
            self.timebase = timebase(self.links, self.mux, period_s)
            lockstep = self.timebase.lockstep
            if self.timebase.commands_take_time:
                for link in self.links:
                    link.keepalive = self.keepalive_stepping
                    link.answer_clock = self._sim_time_s  # an unanswered request: the same periods every run
        elif lockstep:
            self.timebase = LockstepTimebase(self.links, self.mux, period_s)
        else:
            self.timebase = RealtimeTimebase(self.links, self.mux, period_s, on_wait=self.service)
            for link in self.links:
                link.keepalive = self.keepalive
        self.lockstep = lockstep

    @property
    def sim_time_s(self) -> float:
        """The run's time (sim time in lockstep, the loop's clock in realtime)."""
        return self.timebase.sim_time_s

    def _sim_time_s(self) -> float:
        return self.timebase.sim_time_s

    def sync(self) -> None:
        """Lockstep: learn every vehicle's sim time before the first step (nothing to do in realtime)."""
        self.timebase.sync()

    def step(self, *, fresh_states: bool = False) -> None:
        """One loop period on every vehicle, then what must flow, the links' health and the supervisor.

        Lockstep: waits until every vehicle has answered the previous advance, asks all to advance and, with
        ``fresh_states``, returns as soon as every position stamped at the end of the period is in (the game
        loop decides then); otherwise once the whole period's telemetry is in.
        """
        self._waited = False
        self.timebase.wait_period(fresh_states=fresh_states)
        self._waited = True
        self.service(force_stream=True)
        self.check()

    def check(self) -> None:
        """Every vehicle's health: its link (realtime), the supervisor's verdict on what it shows."""
        if not self.lockstep:
            # A lockstep vehicle speaks only when asked: its silence while the runner waits on something else
            # (a command's retry after a lost ACK) is the runner's, not a lost link; an advance it leaves
            # unanswered is the driver's timeout (lockstep.TIMEOUT_S).
            for link in self.links:
                link.check_alive()
        self.supervisor.check()

    def finish_step(self, *, fresh_states: bool = False) -> None:
        """Finish a step cut short by an error about one vehicle, once that vehicle has left (:meth:`retire`)."""
        if not self._waited:
            self.timebase.resume_period(fresh_states=fresh_states)
            self._waited = True
            self.service(force_stream=True)
        self.check()

    def retire(self, name: str, link: VehicleLink) -> None:
        """A vehicle leaves the run: time no longer waits for it, nobody reads or supervises its link."""
        self.links = tuple(other for other in self.links if other is not link)
        self.timebase.retire(link)
        self.mux.retire(link)
        self.mux.streams.pop(name, None)
        self.supervisor.forget(name)

    def service(self, *, force_stream: bool = False) -> None:
        """Streams, GCS heartbeats (1 Hz) and, in realtime, TIMESYNC requests."""
        self.mux.service(
            self.timebase.heartbeat_clock_s(), timesync=not self.lockstep, force_stream=force_stream
        )

    def keepalive(self) -> None:
        """Realtime, while a command waits for its answer: streams and heartbeats go on, every link read."""
        self.mux.wait_any(0.0)
        self.service()
        self.supervisor.check()

    def keepalive_stepping(self) -> None:
        """Real firmware in lockstep, while a command waits for its answer: one period passes (it answers then).

        No input barrier: the firmware's receiver may be busy with that very command until its clock moves.
        """
        if isinstance(self.timebase, FirmwareLockstepTimebase):
            self.timebase.wait_period(barrier=False)
        else:
            self.timebase.wait_period()
        self.service(force_stream=True)
        self.supervisor.check()

    def pump_holding(self) -> None:
        """Time passing while the holds take effect at the end (lockstep: advances; no supervision)."""
        if self.lockstep:
            with contextlib.suppress(LinkLostError):
                self.timebase.wait_period()
        else:
            self.mux.wait_any(0.02)
            self.service()

    def close(self) -> None:
        """Release the multiplexer's selector."""
        self.mux.close()


class EventSink(Protocol):
    """Where events go besides the console (a recorder)."""

    def event(self, t_s: float, text: str, level: str = "info") -> None:
        """One event."""
        ...


class EventLog:
    """A run's events, stamped with its time, to the recorder and the console (warnings also to ``warn``)."""

    def __init__(
        self,
        clock: Callable[[], float],
        *,
        recorder: EventSink | None = None,
        log: Callable[[str], None] = print,
        warn: Callable[[str], None] | None = None,
    ) -> None:
        """``clock``: the run's time; ``warn`` (default ``log``) gets warning and worse."""
        self.clock = clock
        self.recorder: EventSink = recorder or NullRecorder()
        self.log = log
        self.warn = warn or log
        self.events: list[GameEvent] = []

    def __call__(self, text: str, level: Level = "info") -> None:
        """Log one event now."""
        t = self.clock()
        self.events.append(GameEvent(t, text, level))
        self.recorder.event(t, text, level)
        line = self.line(self.events[-1])
        if level in LOUD_LEVELS:
            self.warn(line)
        else:
            self.log(line)

    @staticmethod
    def line(event: GameEvent) -> str:
        """``[    t.tt s] text``: how an event reads on the console."""
        return f"[{event.t_s:8.2f} s] {event.text}"
