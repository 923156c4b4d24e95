"""The perimeter-sim process: its vehicles' endpoints, one clock, one ``selectors`` loop, the signals.

:class:`VehicleServer` serves K vehicles (``perimeter-sim --count K``; K = 1 is the single vehicle), each
its own :class:`~sim.mavlink_io.VehicleEndpoint` (own UDP port, system id, peers, streams), from one loop
with timeouts and no threads:

- realtime: the clock says how many 10 ms ticks are due; every vehicle takes them, one tick at a time;
- lockstep: a vehicle's advance (MAV_CMD_USER_1) that steps is parked by its endpoint; when every driven
  vehicle (one a client has advanced since boot or its reset, and within the last ``GROUP_TIMEOUT_S`` of
  wall time) has one parked, the process steps them all, each to the time it asked for, in vehicle order,
  then each answers its requester (the interval's frames, the ACK last) and goes on with the input that
  came meanwhile. One advance for all the vehicles, and every link's exactly-once rules unchanged
  (docs/sim-mavlink.md, "Many vehicles in one process"). Which vehicles step together changes when they
  step, never what happens to any of them: each acts on its own input in its own order.

Stops on SIGINT / SIGTERM, or when the launcher's pipe (``--exit-on-eof``) reaches end of file.
"""

from __future__ import annotations

import math
import os
import selectors
import signal
import socket
import sys
import time
from collections.abc import Sequence
from typing import Any

from sim.clock import LockstepClock, RealtimeClock
from sim.mavlink_io import VehicleEndpoint

MAX_CATCHUP_TICKS = 50
#: lockstep: a vehicle whose client has not asked for an advance this long (wall clock) no longer holds
#: the others back, until it asks again (below the 5 s after which the runner's driver gives a link up)
GROUP_TIMEOUT_S = 2.0


def launcher_gone(fd: int) -> bool:
    """The launcher's pipe (``--exit-on-eof``) is readable: whether that is its end of file (it is gone)."""
    try:
        data = os.read(fd, 4096)
    except BlockingIOError:
        return False
    except OSError:
        data = b""
    return not data


class VehicleServer:
    """The loop of one perimeter-sim process over its vehicles' endpoints (``endpoints``, in vehicle order)."""

    def __init__(
        self,
        endpoints: Sequence[VehicleEndpoint],
        clock: RealtimeClock | LockstepClock,
        *,
        exit_on_eof_fd: int | None = None,
    ) -> None:
        """``exit_on_eof_fd``: stop when this descriptor (the launcher's pipe) reaches end of file."""
        if not endpoints:
            raise ValueError("a perimeter-sim process serves one vehicle at least")
        self.endpoints = list(endpoints)
        for endpoint in self.endpoints:
            endpoint.should_stop = lambda: self._stop
        self.clock = clock
        self.exit_on_eof_fd = exit_on_eof_fd
        self._stop = False
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._old_handlers: dict[int, Any] = {}  # signal -> the handler to put back
        self._old_wakeup = -1
        self._left_out: set[int] = set()  # driven vehicles the group no longer waits for (said once)

    @property
    def stopping(self) -> bool:
        """Whether a stop was asked (a vehicle's long advance then ends without its ACK)."""
        return self._stop

    # -- signals ----------------------------------------------------------------------------------------
    def request_stop(self, *_: object) -> None:
        """Ask the loop to end (signal handler)."""
        self._stop = True

    def install_signal_handlers(self) -> None:
        """Route SIGINT/SIGTERM to a clean stop (call before announcing readiness)."""
        if self._old_handlers:
            return
        self._old_wakeup = signal.set_wakeup_fd(self._wake_w.fileno())
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old_handlers[sig] = signal.signal(sig, self.request_stop)

    def _restore_signal_handlers(self) -> None:
        if not self._old_handlers:
            return
        signal.set_wakeup_fd(self._old_wakeup)
        for sig, handler in self._old_handlers.items():
            signal.signal(sig, handler)
        self._old_handlers.clear()

    # -- the loop ---------------------------------------------------------------------------------------
    def run(self, *, install_signals: bool = True) -> int:
        """Serve until SIGINT/SIGTERM; returns the exit code (0)."""
        sel = selectors.DefaultSelector()
        if install_signals:
            self.install_signal_handlers()
        for endpoint in self.endpoints:
            sel.register(endpoint.sock, selectors.EVENT_READ, endpoint)
        sel.register(self._wake_r, selectors.EVENT_READ, "wake")
        if self.exit_on_eof_fd is not None:
            sel.register(self.exit_on_eof_fd, selectors.EVENT_READ, "parent")
        try:
            for endpoint in self.endpoints:
                endpoint.emit_boot()  # telemetry due at t = 0 (to --out listeners)
            while not self._stop:
                timeout = self._run_due_ticks()
                for key, _ in sel.select(timeout):
                    if isinstance(key.data, VehicleEndpoint):
                        key.data.drain_socket()
                    elif key.data == "parent":
                        self._check_parent(key.fd)
                    else:
                        self._drain_wake()
                if self.clock.lockstep:
                    self.step_parked()
        finally:
            self._restore_signal_handlers()
            sel.close()
            self.close()
        return 0

    def step_parked(self) -> None:
        """Lockstep: once every driven vehicle has an advance parked, step them all, then let them go on."""
        endpoints = self.endpoints
        if len(endpoints) == 1:  # one vehicle: it steps when it asks (and this path allocates nothing)
            endpoint = endpoints[0]
            while endpoint.parked is not None and not self._stop:
                endpoint.step_parked()
                if self._stop:
                    return
                endpoint.resume()
            return
        while not self._stop:
            waiting = [e for e in endpoints if e.parked is not None]
            if not waiting:
                return
            if len(waiting) < len(endpoints):
                now = time.monotonic()
                if any(
                    e.parked is None and e.driven and now - e.last_asked_s < GROUP_TIMEOUT_S
                    for e in endpoints
                ):
                    return  # a driven vehicle has not asked yet
                self._note_left_out(now)
            elif self._left_out:
                self._left_out = set()  # every vehicle asked: none is left out any more
            for endpoint in waiting:
                endpoint.step_parked()
                if self._stop:
                    return
            for endpoint in waiting:
                endpoint.resume()

    def _note_left_out(self, now: float) -> None:
        """One line on stderr when a driven vehicle stops being waited for (its client stopped asking)."""
        left = {
            e.protocol.sysid
            for e in self.endpoints
            if e.driven and e.parked is None and now - e.last_asked_s >= GROUP_TIMEOUT_S
        }
        for sysid in sorted(left - self._left_out):
            print(
                f"perimeter-sim: lockstep: sysid {sysid} was not advanced for {GROUP_TIMEOUT_S:g} s: the "
                "others step without it until its client asks again",
                file=sys.stderr,
                flush=True,
            )
        self._left_out = left

    def _drain_wake(self) -> None:
        try:
            while self._wake_r.recv(512):
                pass
        except (BlockingIOError, InterruptedError):
            pass

    def _check_parent(self, fd: int) -> None:
        """The launcher's pipe is readable: end of file (the launcher is gone) stops the vehicles."""
        if launcher_gone(fd):
            self._stop = True

    def close(self) -> None:
        """Close the sockets."""
        for endpoint in self.endpoints:
            endpoint.close()
        for s in (self._wake_r, self._wake_w):
            s.close()

    def _run_due_ticks(self) -> float:
        """Run the realtime ticks that are due, for every vehicle; return the select timeout in wall seconds."""
        clock = self.clock
        if isinstance(clock, LockstepClock):
            return 0.5
        lead = self.endpoints[0].autopilot  # (every vehicle has taken the same ticks: no reset in realtime)
        tick_s = lead.tick_s
        target_ticks = math.floor(clock.target_sim_s() / tick_s + 1e-9)
        behind = target_ticks - lead.tick_index
        if behind > 2 * MAX_CATCHUP_TICKS:
            clock.rebase(lead.t_s)  # the CPU cannot keep up: slip instead of bursting
            behind = 1
        for _ in range(min(behind, MAX_CATCHUP_TICKS)):
            for endpoint in self.endpoints:
                endpoint.tick()
            if self._stop:
                break
        return clock.wall_delay_s((lead.tick_index + 1) * tick_s)
