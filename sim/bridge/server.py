"""The physics process of ``perimeter-sim --physics-for ardupilot-json|px4-hil``: one loop, no threads.

The process binds the firmware's port (ArduPilot: UDP 9002 + 10 N; PX4: TCP 4560 + N) and the runner's
clock link (UDP 14560 + 10 N, or ``--port``), prints one ready line, and serves:

- lockstep (``--lockstep``): each advance on the clock link becomes that much firmware time
  (:meth:`~sim.bridge.ardupilot_json.ArduPilotJsonBridge.advance_to`), then the clock link answers; between
  advances the firmware waits, its resends are dropped;
- realtime (``--speedup X``, default 1): the process itself advances the firmware's clock at X times the
  wall clock (for a ground station flying the firmware by hand; nothing to drive).

Stops on SIGINT / SIGTERM, when the launcher's pipe closes (``--exit-on-eof``), or with an error line and
exit code 1 when the firmware is lost (it exited or hangs).
"""

from __future__ import annotations

import contextlib
import gc
import selectors
import signal
import socket
import sys
from typing import Any, Protocol

from sim.bridge.clock_link import ClockLink
from sim.bridge.errors import FirmwareLostError
from sim.clock import RealtimeClock
from sim.server import launcher_gone

__all__ = ["Bridge", "PhysicsServer"]

REALTIME_SLIP_S = 0.5  # realtime: a process this far behind its clock slips instead of bursting


class Bridge(Protocol):
    """A firmware interface (ArduPilot JSON, PX4 HIL): its socket, its clock, its advance."""

    @property
    def t_us(self) -> int:
        """The firmware's clock (µs)."""
        ...

    @property
    def address(self) -> tuple[str, int]:
        """The firmware's port (host, port) this side binds."""
        ...

    def fileno(self) -> int:
        """The socket to wait on."""
        ...

    def drain(self) -> None:
        """Take what the firmware sent (non-blocking)."""

    def advance_to(self, t_target_us: int) -> None:
        """The firmware's clock up to ``t_target_us`` (whole frames), then hold."""

    def close(self) -> None:
        """Close the sockets."""


class PhysicsServer:
    """The loop of one physics process (see the module docstring)."""

    def __init__(
        self,
        bridge: Bridge,
        clock_link: ClockLink,
        *,
        realtime: RealtimeClock | None,
        exit_on_eof_fd: int | None = None,
    ) -> None:
        """``realtime`` None: lockstep (the clock link drives); ``exit_on_eof_fd``: the launcher's pipe."""
        self.bridge = bridge
        self.clock_link = clock_link
        self.realtime = realtime
        self.exit_on_eof_fd = exit_on_eof_fd
        self._stop = False
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._old: dict[int, Any] = {}

    def request_stop(self, *_: object) -> None:
        """Ask the loop to end (signal handler)."""
        self._stop = True

    def install_signal_handlers(self) -> None:
        """SIGINT / SIGTERM end the loop cleanly (before the ready line)."""
        signal.set_wakeup_fd(self._wake_w.fileno())
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self.request_stop)

    def run(self) -> int:
        """Serve until stopped; the exit code (0, or 1 when the firmware was lost)."""
        sel = selectors.DefaultSelector()
        sel.register(self.clock_link.fileno(), selectors.EVENT_READ, "clock")
        firmware_fd = self.bridge.fileno()
        sel.register(firmware_fd, selectors.EVENT_READ, "firmware")
        sel.register(self._wake_r, selectors.EVENT_READ, "wake")
        if self.exit_on_eof_fd is not None:
            sel.register(self.exit_on_eof_fd, selectors.EVENT_READ, "parent")
        # the frame loop makes short-lived lists and no cycles: what was built stays out of the collector's
        # way, and its youngest generation is collected rarely (it cost a few % of a frame)
        gc.freeze()
        gc.set_threshold(50_000, 50, 100)
        try:
            while not self._stop:
                timeout = self._run_realtime()
                for key, _ in sel.select(timeout):
                    self._on_ready(key)
                if self.bridge.fileno() != firmware_fd:  # PX4 connected: wait on its connection
                    sel.unregister(firmware_fd)
                    firmware_fd = self.bridge.fileno()
                    sel.register(firmware_fd, selectors.EVENT_READ, "firmware")
        except FirmwareLostError as exc:
            print(f"perimeter-sim: the firmware is lost: {exc}", file=sys.stderr, flush=True)
            return 1
        finally:
            sel.close()
            self.close()
        return 0

    def _on_ready(self, key: selectors.SelectorKey) -> None:
        what = key.data
        if what == "clock":
            for adv in self.clock_link.drain():
                if self.realtime is None:
                    self.bridge.advance_to(adv.target_ms * 1000)
                    self.clock_link.finish(adv)
        elif what == "firmware":
            self.bridge.drain()
        elif what == "parent":
            self._stop = self._stop or launcher_gone(key.fd)
        else:
            with contextlib.suppress(BlockingIOError, InterruptedError):
                while self._wake_r.recv(512):
                    pass

    def _run_realtime(self) -> float:
        """Realtime: advance the firmware to the clock's time; the select timeout (lockstep: 0.5 s)."""
        clock = self.realtime
        if clock is None:
            return 0.5
        target_us = int(clock.target_sim_s() * 1e6)
        if target_us - self.bridge.t_us > REALTIME_SLIP_S * 1e6 * clock.speedup:
            clock.rebase(self.bridge.t_us * 1e-6)  # the CPU cannot keep up: slip instead of bursting
            target_us = self.bridge.t_us
        self.bridge.advance_to(target_us)
        return min(0.01, max(clock.wall_delay_s(self.bridge.t_us * 1e-6 + 0.001), 0.0))

    def close(self) -> None:
        """Restore the signal handlers, close the sockets."""
        if self._old:
            signal.set_wakeup_fd(-1)
            for sig, handler in self._old.items():
                signal.signal(sig, handler)
            self._old.clear()
        self.bridge.close()
        self.clock_link.close()
        for s in (self._wake_r, self._wake_w):
            s.close()
