"""A telemetry radio's bandwidth: the fault proxy's byte limit and queue, and the serial path over a pty at 57600.

The proxy (``python -m perimeter_mav.link.faultproxy --baud 57600``) and the pty bridge
(``python -m perimeter_mav.link.ptybridge``) run as processes between real UDP sockets / a real pty pair.
What is asserted of time is the proxy's own behaviour: over any interval it delivers no more than the limit
allows (+ one datagram in flight), and a datagram behind a queue waits at least the queue's bytes / rate.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from perimeter_mav.link.ptybridge import split_frames
from perimeter_mav.mavwire import mavlink2 as M
from perimeter_mav.runner.demo import play_on_links, sim_homes
from perimeter_mav.runner.processes import sim_pair
from perimeter_mav.scenario import from_mapping
from tests.conftest import stop_process_group

pytestmark = pytest.mark.loopback
REPO = Path(__file__).resolve().parents[2]
RATE_BPS = 5760.0  # 57600 baud, 8N1
SMALL = {"game": {"R_m": 3.0, "r0_over_R": 2.0}, "defender": {"takeoff_altitude_m": 2.0}}


def _pair() -> tuple[socket.socket, socket.socket]:
    """A client socket and a target socket on loopback (free ports)."""
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))
    target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target.bind(("127.0.0.1", 0))
    target.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    return client, target


def _receive(sock: socket.socket, count: int, timeout_s: float) -> list[tuple[float, bytes]]:
    """Up to ``count`` datagrams with their arrival times (time.monotonic()), within ``timeout_s``."""
    out: list[tuple[float, bytes]] = []
    deadline = time.monotonic() + timeout_s
    while len(out) < count:
        left = deadline - time.monotonic()
        if left <= 0:
            break
        sock.settimeout(left)
        try:
            data, _ = sock.recvfrom(65535)
        except TimeoutError:
            break
        out.append((time.monotonic(), data))
    return out


def test_the_proxy_delivers_no_more_than_the_baud_rate_and_everything_it_queued(fault_proxy):
    client, target = _pair()
    proxy = fault_proxy(target.getsockname()[1], "--baud", "57600", "--queue-bytes", "100000")
    try:
        size, count = 240, 60  # 14.4 kB: 2.5 s at 5760 B/s, offered in a few milliseconds
        for i in range(count):
            client.sendto(bytes([i]) * size, ("127.0.0.1", proxy.port))
        got = _receive(target, count, timeout_s=15.0)
        counters = proxy.stop()
    finally:
        client.close()
        target.close()
    assert [d[0] for _, d in got] == list(range(count))  # all of them, in order
    (t_first, _), (t_last, _) = got[0], got[-1]
    after_first = size * (count - 1)
    assert after_first <= RATE_BPS * (t_last - t_first) + size  # the limit, + one datagram in flight
    up = counters["up"]
    assert up["rate_Bps"] == RATE_BPS
    assert up["bytes_in"] == up["bytes_out"] == size * count and up["overflowed"] == 0
    assert up["queue_max_bytes"] > 10 * size  # the burst waited in the queue


def test_a_datagram_waits_for_the_bytes_queued_ahead_of_it(fault_proxy):
    client, target = _pair()
    proxy = fault_proxy(target.getsockname()[1], "--bandwidth-Bps", "2000")
    try:
        ahead = 8 * 250  # one second's bytes at 2000 B/s
        t_sent = time.monotonic()
        for _ in range(8):
            client.sendto(b"q" * 250, ("127.0.0.1", proxy.port))
        client.sendto(b"!", ("127.0.0.1", proxy.port))
        got = _receive(target, 9, timeout_s=10.0)
        proxy.stop()
    finally:
        client.close()
        target.close()
    assert len(got) == 9 and got[-1][1] == b"!"
    assert got[-1][0] - t_sent >= (ahead + 1) / 2000.0  # a byte sees the queue ahead of it / the rate


def test_a_full_queue_drops_at_the_tail_and_counts_it(fault_proxy):
    client, target = _pair()
    proxy = fault_proxy(target.getsockname()[1], "--bandwidth-Bps-up", "1000", "--queue-bytes", "1000")
    try:
        for i in range(20):  # 4 kB offered at once into a 1 kB queue
            client.sendto(bytes([i]) * 200, ("127.0.0.1", proxy.port))
        got = _receive(target, 20, timeout_s=6.0)
        counters = proxy.stop()
    finally:
        client.close()
        target.close()
    up = counters["up"]
    assert up["overflowed"] > 0 and up["sent"] + up["overflowed"] == 20 == up["bytes_in"] / 200
    assert len(got) == up["sent"] and up["queue_max_bytes"] <= 1000
    assert [d[0] for _, d in got[:5]] == list(range(5))  # the head of the burst went through: tail drop
    assert "rate_Bps" not in counters["down"]  # the other direction is unlimited


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (("--baud", "0"), "must be > 0"),
        (("--baud", "57600", "--bandwidth-Bps", "5760"), "give one"),
        (("--baud", "57600", "--queue-bytes", "100"), "at least 280"),
        (("--bandwidth-Bps", "fast"), "not a number"),
    ],
)
def test_bad_bandwidth_flags_are_one_line_and_exit_2(args: tuple[str, ...], says: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "perimeter_mav.link.faultproxy", "--target", "127.0.0.1:9", *args],
        capture_output=True,
        text=True,
        timeout=30,
        cwd=REPO,
    )
    assert proc.returncode == 2 and says in proc.stderr and "Traceback" not in proc.stderr


def test_split_frames_cuts_a_byte_stream_at_mavlink_frames() -> None:
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    a = mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav)
    b = mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)
    stream = bytearray(b"\x00\x11" + a + b + b[:5])
    frames, used = split_frames(stream)
    assert frames == [bytes(a), bytes(b)] and used == len(stream) - 5  # noise skipped, a frame cut short kept


# ----------------------------------------------------------------- the serial path over a pty at 57600
class PtyBridge:
    """``python -m perimeter_mav.link.ptybridge`` between a serial client and a UDP vehicle."""

    def __init__(self, target_port: int, baud: int = 57600) -> None:
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "perimeter_mav.link.ptybridge",
                "--target",
                f"127.0.0.1:{target_port}",
                "--baud",
                str(baud),
                "--exit-on-eof",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            cwd=REPO,
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line.startswith("ptybridge ready:"):
            stop_process_group(self.proc)
            raise RuntimeError(f"ptybridge did not start: {line!r}")
        self.device = line.split("device=")[1].split()[0]
        self.url = f"serial:{self.device}:{baud}"

    def stop(self) -> dict:
        """Stop it; its counters per direction."""
        self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=5)
            return json.loads(out.strip().splitlines()[-1])  # type: ignore[no-any-return]
        except (subprocess.TimeoutExpired, ValueError, IndexError):
            stop_process_group(self.proc)
            return {}


@pytest.fixture
def pty_bridge() -> Iterator:
    bridges: list[PtyBridge] = []

    def _make(target_port: int) -> PtyBridge:
        bridges.append(PtyBridge(target_port))
        return bridges[-1]

    try:
        yield _make
    finally:
        for b in bridges:
            if b.proc.poll() is None:
                stop_process_group(b.proc)


def _args(role: str, home: str, *extra: str) -> list[str]:
    vehicle, sysid = ("quad", "1") if role == "defender" else ("rover", "2")
    return ["--vehicle", vehicle, "--autopilot", "ardupilot", "--sysid", sysid, f"--home={home}", *extra]


def test_a_realtime_game_over_serial_ptys_at_57600_baud(pty_bridge):
    # both vehicles on a serial port (the link's termios path at B57600) behind a 5760 B/s radio each way:
    # connected, streamed, commanded (mode, arm, takeoff, setpoints) and a game played to its end
    s = from_mapping(SMALL)
    d_home, a_home = sim_homes(s)
    clock = ("--speedup", "1")  # the radio's bytes per wall-clock second: the vehicles at real time
    with sim_pair(_args("defender", d_home, *clock), _args("intruder", a_home, *clock)) as (d, a):
        bridges = [pty_bridge(d.port), pty_bridge(a.port)]
        result = play_on_links(
            s, bridges[0].url, bridges[1].url, lockstep=False, log=lambda _m: None
        ).to_json()
        counters = [b.stop() for b in bridges]
    assert result.get("error") is None, result.get("error")
    assert result["links"]["defender"]["endpoint"] == bridges[0].url
    assert result["terminal_event"] in ("capture", "breach") and result["loop"]["ticks"] > 20
    # what the vehicles push beyond the game's streams was stopped once they were ready (realtime)
    stopped = [e["text"] for e in result["events"] if "streams the game does not read stopped" in e["text"]]
    assert len(stopped) == 2 and all("GLOBAL_POSITION_INT" in t and "ATTITUDE," in t for t in stopped), (
        stopped
    )
    assert not any("LOCAL_POSITION_NED" in t or "HEARTBEAT" in t for t in stopped), stopped
    for c in counters:
        for way in ("up", "down"):
            assert c[way]["rate_Bps"] == RATE_BPS and c[way]["overflowed"] == 0, c
            assert c[way]["in_Bps_max"] < 0.8 * RATE_BPS, c  # the game's telemetry fits the radio


def _demo_game(fault_proxy, *radio: str) -> tuple[dict, list[dict]]:
    """The demo scenario in realtime on perimeter-sim, each vehicle behind a fault proxy with ``radio``."""
    s = from_mapping({})
    d_home, a_home = sim_homes(s)
    clock = ("--speedup", "1")
    with sim_pair(_args("defender", d_home, *clock), _args("intruder", a_home, *clock)) as (d, a):
        proxies = [fault_proxy(d.port, *radio), fault_proxy(a.port, *radio)]
        result = play_on_links(
            s, proxies[0].url, proxies[1].url, lockstep=False, log=lambda _m: None
        ).to_json()
        counters = [p.stop() for p in proxies]
    assert result.get("error") is None, result.get("error")
    return result, counters


@pytest.mark.slow
@pytest.mark.extended  # two realtime demo games (76 s); the serial test below plays one over 57600 in the default run
def test_the_demo_game_over_a_57600_baud_radio_per_vehicle_is_the_game_on_an_unlimited_link(fault_proxy):
    free, _ = _demo_game(fault_proxy)
    radio, counters = _demo_game(fault_proxy, "--baud", "57600")
    assert radio["winner"] == free["winner"] and radio["terminal_event"] == free["terminal_event"]
    assert radio["l_d_over_R"] == pytest.approx(free["l_d_over_R"], abs=0.02)
    for c in counters:  # the whole run, start included: every 5 s window below 80 % of the radio each way
        for way in ("up", "down"):
            assert c[way]["overflowed"] == 0, c
            assert c[way]["in_Bps_max"] < 0.8 * RATE_BPS, c
