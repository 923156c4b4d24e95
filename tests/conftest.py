"""Shared fixtures: free loopback ports, perimeter-sim processes that are always stopped, a lockstep link.

Every process a test starts runs in its own process group and is stopped (SIGTERM, then SIGKILL of the
group) in a ``finally``; everything binds 127.0.0.1.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from perimeter_mav.runner.processes import SimProcess
from perimeter_mav.runner.processes import start_sim as launch_sim

REPO = Path(__file__).resolve().parents[1]

# Ctrl-C tests send SIGINT to a command they started and expect it to stop cleanly. A process started with
# SIGINT ignored -- a background job of a non-interactive shell (`pytest &`, `nohup`) -- passes SIG_IGN on
# to every child, and a Python child then keeps ignoring SIGINT, as POSIX intends for background jobs:
# the command plays on to its end and the test fails (issue 11, item 8: that is where the interrupt went).
# A handler (not SIG_IGN) here is reset to the default by exec, so the children start as from a terminal.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def run_cli(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    """``perimeter-mav ARGS`` as a user runs it (a new process, the repository as its working directory)."""
    return subprocess.run(
        [sys.executable, "-m", "perimeter_mav.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
    )


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def stop_process_group(proc: subprocess.Popen, timeout_s: float = 5.0) -> int | None:
    """SIGTERM the process group of ``proc``, wait, then SIGKILL it; returns the exit code."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout_s)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)  # leftover children of the group
    try:
        return proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        return None


@pytest.fixture
def udp_port() -> int:
    """A free UDP port on 127.0.0.1."""
    return free_udp_port()


@pytest.fixture
def start_sim() -> Iterator:
    """Factory: ``start_sim("--autopilot", "px4", ...)`` -> SimProcess on a free port; all stopped at teardown.

    The project's own launcher (``perimeter_mav.runner.processes.start_sim``): own process group, a stdin
    pipe that ends the vehicle with pytest, the port read from the ready line.
    """
    procs: list[SimProcess] = []

    def _start(*args: str, port: int = 0) -> SimProcess:
        sp = launch_sim("test-vehicle", args, port=port)
        procs.append(sp)
        return sp

    try:
        yield _start
    finally:
        for sp in procs:
            sp.stop()


class LockstepLink:
    """A minimal client of the lockstep protocol over a raw UDP socket and pymavlink's codec."""

    def __init__(
        self,
        port: int,
        *,
        sysid: int = 1,
        src_system: int = 255,
        signing_key: bytes | None = None,
        gcs_heartbeat: bool = False,
    ):
        """``gcs_heartbeat``: a ground station's HEARTBEAT before every command (PX4 sends its STATUSTEXTs
        only to a link that sent one within 2.5 s)."""
        from pymavlink.dialects.v20 import ardupilotmega as mav

        self.mav_mod = mav
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # a long advance arrives as one burst (about 70 datagrams per sim second at default rates):
        # a large receive buffer keeps a busy machine from dropping the tail, ACK included
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(10.0)
        self.addr = ("127.0.0.1", port)
        self.sysid = sysid
        self.mav = mav.MAVLink(None, srcSystem=src_system, srcComponent=190)
        self.mav.robust_parsing = True
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        self.raw: list[bytes] = []
        self._pending: list = []  # messages received, not yet returned
        self.gcs_heartbeat = gcs_heartbeat

    def send(self, msg) -> None:
        """Pack and send one message."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendto(buf, self.addr)

    def send_raw(self, data: bytes) -> None:
        """Send raw bytes (garbage tests)."""
        self.sock.sendto(data, self.addr)

    def recv_all(self, until=None, timeout_s: float = 10.0) -> list:
        """Receive messages until ``until(msg)`` is true (returns all including that one)."""
        out = []
        deadline = time.monotonic() + timeout_s
        while True:
            while self._pending:  # a datagram carries several messages: the rest wait for the next call
                m = self._pending.pop(0)
                out.append(m)
                if until is not None and until(m):
                    return out
            if time.monotonic() >= deadline:
                break
            self.sock.settimeout(max(0.01, deadline - time.monotonic()))
            try:
                data, _ = self.sock.recvfrom(65535)
            except TimeoutError:
                break
            self.raw.append(data)
            self._pending.extend(self.mav.parse_buffer(data) or [])
        if until is not None:
            raise TimeoutError(f"no matching message within {timeout_s} s ({len(out)} received)")
        return out

    def command(self, command: int, *params: float) -> tuple[object, list]:
        """COMMAND_LONG; returns (ack, messages received up to it)."""
        p = [*params, *([0.0] * (7 - len(params)))]
        if self.gcs_heartbeat:
            m = self.mav_mod
            self.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))
        self.send(self.mav_mod.MAVLink_command_long_message(self.sysid, 1, command, 0, *p))
        msgs = self.recv_all(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command)
        return msgs[-1], msgs

    def advance(self, dt_s: float) -> list:
        """Lockstep advance; returns the telemetry of the interval (the ACK is the last element)."""
        ack, msgs = self.command(31010, dt_s)
        assert ack.result == 0, ack
        return msgs

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


@pytest.fixture
def lockstep_link() -> Iterator:
    """Factory of :class:`LockstepLink` objects, closed at teardown."""
    links: list[LockstepLink] = []

    def _make(port: int, **kw) -> LockstepLink:
        link = LockstepLink(port, **kw)
        links.append(link)
        return link

    try:
        yield _make
    finally:
        for link in links:
            link.close()


class FaultProxy:
    """``perimeter_mav.link.faultproxy`` as a process between a client and ``target_port`` (see that file)."""

    def __init__(self, target_port: int, *args: str):
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "perimeter_mav.link.faultproxy",
                "--target",
                f"127.0.0.1:{target_port}",
                "--exit-on-eof",
                *args,
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line.startswith("faultproxy ready:"):
            err = self.proc.stderr.read() if self.proc.stderr else ""
            stop_process_group(self.proc)
            raise RuntimeError(f"faultproxy did not start: {line!r} {err}")
        self.port = int(line.split("listen=")[1].split()[0].rsplit(":", 1)[1])
        self.url = f"udpout:127.0.0.1:{self.port}"
        self.counters: dict | None = None

    def stop(self) -> dict:
        """Stop it; returns its counters (per direction: sent, dropped, duplicated, ...)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                out, _ = self.proc.communicate(timeout=5)
                import json

                self.counters = json.loads(out.strip().splitlines()[-1])
            except (subprocess.TimeoutExpired, ValueError, IndexError):
                stop_process_group(self.proc)
        return self.counters or {}


@pytest.fixture
def fault_proxy() -> Iterator:
    """Factory: ``fault_proxy(target_port, "--loss", "0.05")`` -> FaultProxy; all stopped at teardown."""
    proxies: list[FaultProxy] = []

    def _make(target_port: int, *args: str) -> FaultProxy:
        fp = FaultProxy(target_port, *args)
        proxies.append(fp)
        return fp

    try:
        yield _make
    finally:
        for fp in proxies:
            fp.stop()
            stop_process_group(fp.proc)
