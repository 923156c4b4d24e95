"""Starting and stopping ``perimeter-sim`` vehicle processes for the demo, the experiments and the tests.

Each vehicle is its own process on a free loopback port (``--port 0``; the port is read from the ready
line). Every process is started in its own process group and always stopped (SIGTERM, then SIGKILL). It
also gets ``--exit-on-eof`` and a pipe on its stdin that only this process holds: if this process dies in
any way (``kill -9`` included), the kernel closes the pipe and the vehicle exits by itself, so no vehicle
outlives the demo or experiment that started it.
"""

from __future__ import annotations

import contextlib
import os
import re
import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

_READY = re.compile(r"perimeter-sim ready: .* udp=(?P<host>[\d.]+):(?P<port>\d+)")


class SimStartError(RuntimeError):
    """A vehicle process did not come up; carries what it printed."""


@dataclass(slots=True)
class VehicleProcess:
    """A running vehicle process (perimeter-sim, or a real SITL under the watchdog) and its endpoint."""

    name: str
    proc: subprocess.Popen[str]
    exit_stderr: str = field(default="", kw_only=True)  # what it printed on stderr, read when stopped

    @property
    def url(self) -> str:
        """The MAVLink endpoint a client uses."""
        raise NotImplementedError

    def stop(self, timeout_s: float = 5.0, sig: int = signal.SIGTERM) -> int | None:
        """``sig`` (SIGTERM) to the process group, SIGKILL after ``timeout_s``; returns the exit code."""
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout_s)
        if self.proc.stderr is not None and not self.proc.stderr.closed:
            with contextlib.suppress(OSError, ValueError):
                self.exit_stderr = self.proc.stderr.read()
        for stream in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()
        return self.proc.returncode


@dataclass(slots=True)
class SimProcess(VehicleProcess):
    """A running ``perimeter-sim`` process."""

    host: str
    port: int
    ready_line: str = ""

    @property
    def url(self) -> str:
        """The endpoint a client uses (the sim answers every peer that sends it a datagram)."""
        return f"udpout:{self.host}:{self.port}"


def start_sim(name: str, args: Sequence[str], *, port: int = 0, timeout_s: float = 60.0) -> SimProcess:
    """Start ``perimeter-sim ARGS --port PORT`` (0: any free port) and wait for its ready line."""
    cmd = [sys.executable, "-m", "sim", *args, "--port", str(port), "--exit-on-eof"]
    proc = subprocess.Popen(
        cmd,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    assert proc.stdout is not None
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                err = proc.stderr.read() if proc.stderr else ""
                raise SimStartError(f"{name}: perimeter-sim exited with {proc.returncode}: {err.strip()}")
            if sel.select(0.2):
                line = proc.stdout.readline()
                m = _READY.search(line)
                if m:
                    return SimProcess(name, proc, m["host"], int(m["port"]), line.strip())
        raise SimStartError(f"{name}: perimeter-sim printed no ready line within {timeout_s:g} s")
    except BaseException:
        SimProcess(name, proc, "", 0).stop()
        raise
    finally:
        sel.close()


@contextlib.contextmanager
def sim_pair(
    defender_args: Sequence[str], intruder_args: Sequence[str]
) -> Iterator[tuple[SimProcess, SimProcess]]:
    """Both vehicles of one game, always stopped on exit."""
    d = start_sim("defender", defender_args)
    try:
        a = start_sim("intruder", intruder_args)
    except BaseException:
        d.stop()
        raise
    try:
        yield d, a
    finally:
        a.stop()
        d.stop()
