"""A fault-injecting UDP proxy for MAVLink links, each direction on its own, seeded.

Loss, delay, jitter, duplication, reordering, corruption, blackouts, the targeted loss of chosen messages and
a bandwidth limit with a queue (a telemetry radio).

    python -m perimeter_mav.link.faultproxy --target 127.0.0.1:14560 [--listen 127.0.0.1:0] [--loss 0.05] ...

A client sends to the proxy's listen address (``udpout:127.0.0.1:P``, P from the ready line); the proxy
forwards to the target from a socket of its own and sends the target's answers back to the client.
"up" is client -> target, "down" is target -> client. It prints one ready line
``faultproxy ready: listen=HOST:PORT target=HOST:PORT`` and, on SIGTERM / SIGINT / end of stdin with
``--exit-on-eof``, one JSON line of counters, then exits 0.

Targeted loss: ``--drop DIR:MSG[:FIELD=VALUE]:COUNT[@SKIP]`` drops COUNT datagrams going DIR that carry a
MAVLink message MSG (with FIELD == VALUE), after letting the first SKIP of them through, e.g.
``down:COMMAND_ACK:command=22:1`` loses the first NAV_TAKEOFF acknowledgement and
``down:COMMAND_ACK:command=31010:1@300`` the 301st lockstep advance acknowledgement.
``--blackout-on DIR:MSG[:FIELD=VALUE]:N:DURATION`` starts a blackout of DURATION seconds when the Nth such
datagram has passed (e.g. the 20th velocity-only target of a game). ``--blackout START:DURATION``
(seconds after the first datagram) drops everything both ways in that window.

Bandwidth: ``--baud BAUD`` carries BAUD / 10 bytes a second each way, what a serial radio does at that air
rate with 8N1 framing (a start and a stop bit per byte: ``--baud 57600`` is 5760 B/s, a SiK radio at
AIR_SPEED 64 with its serial port at 57600), or ``--bandwidth-Bps N`` (``--bandwidth-Bps-up`` /
``--bandwidth-Bps-down`` for one direction) N bytes a second. Each direction has a queue of ``--queue-bytes``
(default 4096) in front of the link: a datagram leaves when every byte ahead of it and its own have gone out
(the latency a byte sees is the queue ahead of it over the rate), and one that does not fit in the queue is
dropped at the tail and counted (``overflowed``). The limit applies to what survives the other faults, before
the delay. The counters then say, per direction, the bytes offered and delivered (``bytes_in``,
``bytes_out``), the fullest queue (``queue_max_bytes``) and the highest rate offered over
``RATE_WINDOW_S`` seconds (``in_Bps_max``).
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import random
import selectors
import signal
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

Address = tuple[str, int]

BITS_PER_BYTE_8N1 = 10  # a serial byte with 8N1 framing: a start bit, 8 data bits, a stop bit
DEFAULT_QUEUE_BYTES = 4096
MAX_FRAME_BYTES = 280  # the longest MAVLink 2 frame (signed, 255-byte payload): a queue holds at least one
RATE_WINDOW_S = 5.0  # the offered rate's windows (``in_Bps_max``)


@dataclass(slots=True)
class ByteRateLimiter:
    """A link that carries ``rate_Bps`` bytes a second behind a queue of ``queue_bytes`` (tail drop).

    No list of what waits: the link is busy until ``busy_until_s``, so the bytes queued at any time are
    what is left of that at the rate. A datagram admitted at ``now`` is through when the bytes ahead of it
    and its own are.
    """

    rate_Bps: float
    queue_bytes: int = DEFAULT_QUEUE_BYTES
    busy_until_s: float = 0.0
    overflowed: int = 0  # datagrams dropped at the tail of a full queue
    overflowed_bytes: int = 0
    queue_max_bytes: int = 0

    def __post_init__(self) -> None:
        if not self.rate_Bps > 0:
            raise ValueError(f"bandwidth must be > 0 bytes/s, got {self.rate_Bps}")
        if self.queue_bytes < MAX_FRAME_BYTES:
            raise ValueError(
                f"queue must hold at least one frame ({MAX_FRAME_BYTES} bytes), got {self.queue_bytes}"
            )

    def queued_bytes(self, now: float) -> float:
        """Bytes admitted and not through yet at ``now``."""
        return max(self.busy_until_s - now, 0.0) * self.rate_Bps

    def admit(self, size: int, now: float) -> float | None:
        """When the last byte of a datagram of ``size`` bytes offered at ``now`` is through; None: dropped."""
        ahead = self.queued_bytes(now)
        if ahead + size > self.queue_bytes:
            self.overflowed += 1
            self.overflowed_bytes += size
            return None
        self.queue_max_bytes = max(self.queue_max_bytes, round(ahead + size))
        self.busy_until_s = max(self.busy_until_s, now) + size / self.rate_Bps
        return self.busy_until_s


@dataclass(slots=True)
class RateMeter:
    """Bytes per ``window_s`` window from the first one on; the highest window's rate."""

    window_s: float = RATE_WINDOW_S
    total: int = 0
    _start_s: float | None = None
    _window_end_s: float = 0.0
    _in_window: int = 0
    max_Bps: float = 0.0

    def add(self, size: int, now: float) -> None:
        """Count ``size`` bytes at ``now``."""
        self.total += size
        if self._start_s is None:
            self._start_s, self._window_end_s = now, now + self.window_s
        while now >= self._window_end_s:
            self.max_Bps = max(self.max_Bps, self._in_window / self.window_s)
            self._in_window = 0
            self._window_end_s += self.window_s
        self._in_window += size


@dataclass
class Direction:
    """Faults of one direction."""

    loss: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    corrupt: float = 0.0
    sent: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    corrupted: int = 0
    targeted: int = 0
    held: bytes | None = None  # a datagram held back to be sent after the next one (reordering)
    limit: ByteRateLimiter | None = None  # the bandwidth limit and its queue (None: unlimited)
    offered: RateMeter = field(default_factory=RateMeter)  # bytes that arrived to go this way
    bytes_out: int = 0  # bytes delivered


@dataclass
class DropRule:
    """Drop the first ``count`` datagrams of a direction that carry message ``msg`` (with a field value)."""

    direction: str
    msg: str
    field_name: str | None
    value: float | None
    count: int
    skip: int = 0
    seen: int = 0
    done: int = 0


@dataclass(order=True)
class _Due:
    t: float
    n: int
    data: bytes = field(compare=False)
    direction: str = field(compare=False)


def parse_hostport(text: str) -> Address:
    """``HOST:PORT`` (``:PORT``: 127.0.0.1) as an address."""
    host, _, port = text.rpartition(":")
    return host or "127.0.0.1", int(port)


def positive_number(kind: type[int] | type[float]) -> Callable[[str], float]:
    """An argparse type: a number of ``kind`` above 0 (else one line saying so)."""

    def parse(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
        return value

    return parse


def _parse_trigger(text: str) -> tuple[DropRule, float]:
    rule_text, _, duration = text.rpartition(":")
    rule = _parse_drop(rule_text)
    return rule, float(duration)


def _parse_drop(text: str) -> DropRule:
    parts = text.split(":")
    if len(parts) not in (3, 4) or parts[0] not in ("up", "down"):
        raise argparse.ArgumentTypeError(f"--drop wants DIR:MSG[:FIELD=VALUE]:COUNT[@SKIP], got {text!r}")
    field_name = value = None
    if len(parts) == 4:
        field_name, _, v = parts[2].partition("=")
        value = float(v)
    count, _, skip = parts[-1].partition("@")
    return DropRule(parts[0], parts[1].upper(), field_name, value, int(count), int(skip or 0))


class FaultProxy:
    """The proxy's state and loop (see the module docstring)."""

    def __init__(
        self,
        listen: Address,
        target: Address,
        up: Direction,
        down: Direction,
        *,
        seed: int,
        drops: list[DropRule],
        blackouts: list[tuple[float, float]],
        triggers: list[tuple[DropRule, float]] | None = None,
    ) -> None:
        self.rng = random.Random(seed)
        self.dirs = {"up": up, "down": down}
        self.drops = drops
        self.blackouts = blackouts
        self.triggers = list(triggers or [])
        self.client_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client_sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.client_sock.bind(listen)
        self.target_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.target_sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.target_sock.bind(("127.0.0.1", 0))
        self.target = target
        self.client: Address | None = None
        self.queue: list[_Due] = []
        self.n = 0
        self.t0: float | None = None
        self.parser = None
        if drops or self.triggers:
            from pymavlink.dialects.v20 import ardupilotmega as mav

            self.mav = mav
        self.stop = False

    def _carries(self, data: bytes, rule: DropRule) -> bool:
        parser = self.mav.MAVLink(None)
        parser.robust_parsing = True
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:
            return False
        for m in msgs:
            if m.get_type() != rule.msg:
                continue
            if rule.field_name is None or float(getattr(m, rule.field_name, float("nan"))) == rule.value:
                return True
        return False

    def _in_blackout(self, now: float) -> bool:
        if self.t0 is None:
            return False
        t = now - self.t0
        return any(start <= t < start + dur for start, dur in self.blackouts)

    def inject(self, data: bytes, direction: str, now: float) -> None:
        """Apply the faults of ``direction`` to one datagram and queue what survives."""
        d = self.dirs[direction]
        if self.t0 is None:
            self.t0 = now
        d.offered.add(len(data), now)
        for rule in self.drops:
            if rule.direction == direction and rule.done < rule.count and self._carries(data, rule):
                rule.seen += 1
                if rule.seen > rule.skip:
                    rule.done += 1
                    d.targeted += 1
                    return
        for rule, duration in self.triggers:
            if rule.direction == direction and rule.done < 1 and self._carries(data, rule):
                rule.seen += 1
                if rule.seen >= rule.count:
                    rule.done = 1
                    self.blackouts.append((now - self.t0, duration))
        if self._in_blackout(now) or self.rng.random() < d.loss:
            d.dropped += 1
            return
        if d.corrupt and self.rng.random() < d.corrupt and data:
            b = bytearray(data)
            i = self.rng.randrange(len(b))
            b[i] ^= 1 << self.rng.randrange(8)
            data = bytes(b)
            d.corrupted += 1
        copies = 2 if d.dup and self.rng.random() < d.dup else 1
        d.duplicated += copies - 1
        for _ in range(copies):
            delay = d.delay_s + (self.rng.uniform(-d.jitter_s, d.jitter_s) if d.jitter_s else 0.0)
            if d.reorder and self.rng.random() < d.reorder and d.held is None:
                d.held = data  # goes out right after the next datagram of this direction
                d.reordered += 1
                continue
            self._through(d, now, max(delay, 0.0), data, direction)
            if d.held is not None:
                self._through(d, now, max(delay, 0.0), d.held, direction)
                d.held = None

    def _through(self, d: Direction, now: float, delay_s: float, data: bytes, direction: str) -> None:
        """Queue ``data`` to leave after the bandwidth limit (if any) and the delay."""
        t = now
        if d.limit is not None:
            through = d.limit.admit(len(data), now)
            if through is None:
                return  # tail drop: counted by the limiter
            t = through
        self._queue(t + delay_s, data, direction)

    def _queue(self, t: float, data: bytes, direction: str) -> None:
        self.n += 1
        heapq.heappush(self.queue, _Due(t, self.n, data, direction))

    def _flush_due(self, now: float) -> None:
        while self.queue and self.queue[0].t <= now:
            due = heapq.heappop(self.queue)
            try:
                if due.direction == "up":
                    self.target_sock.sendto(due.data, self.target)
                elif self.client is not None:
                    self.client_sock.sendto(due.data, self.client)
                d = self.dirs[due.direction]
                d.sent += 1
                d.bytes_out += len(due.data)
            except OSError:
                pass

    def run(self, eof_fd: int | None) -> None:
        """Serve until stopped."""
        sel = selectors.DefaultSelector()
        sel.register(self.client_sock, selectors.EVENT_READ, "up")
        sel.register(self.target_sock, selectors.EVENT_READ, "down")
        if eof_fd is not None:
            sel.register(eof_fd, selectors.EVENT_READ, "eof")
        while not self.stop:
            now = time.monotonic()
            timeout = max(0.0, self.queue[0].t - now) if self.queue else 0.2
            for key, _ in sel.select(min(timeout, 0.2)):
                if key.data == "eof":
                    if not os.read(eof_fd, 4096):  # type: ignore[arg-type]
                        self.stop = True
                    continue
                sock = key.fileobj
                for _ in range(256):
                    try:
                        data, addr = sock.recvfrom(65535)  # type: ignore[union-attr]
                    except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                        break
                    if key.data == "up":
                        self.client = addr
                    self.inject(data, key.data, time.monotonic())
            self._flush_due(time.monotonic())

    def counters(self) -> dict[str, dict[str, float]]:
        """What happened, per direction (the bandwidth's counters where there is a limit)."""
        keys = ("sent", "dropped", "duplicated", "reordered", "corrupted", "targeted")
        out: dict[str, dict[str, float]] = {}
        for name, d in self.dirs.items():
            c: dict[str, float] = {k: getattr(d, k) for k in keys}
            c["bytes_in"], c["bytes_out"] = d.offered.total, d.bytes_out
            c["in_Bps_max"] = d.offered.max_Bps
            if d.limit is not None:
                c["rate_Bps"] = d.limit.rate_Bps
                c["overflowed"] = d.limit.overflowed
                c["queue_max_bytes"] = d.limit.queue_max_bytes
            out[name] = c
        return out


def build_parser() -> argparse.ArgumentParser:
    """The proxy's flags (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--listen", type=parse_hostport, default=("127.0.0.1", 0))
    p.add_argument("--target", type=parse_hostport, required=True)
    for name in ("loss", "dup", "reorder", "corrupt"):
        p.add_argument(f"--{name}", type=float, default=0.0, help="probability per datagram, both ways")
        p.add_argument(f"--{name}-up", type=float, default=None)
        p.add_argument(f"--{name}-down", type=float, default=None)
    p.add_argument("--delay-ms", type=float, default=0.0)
    p.add_argument("--jitter-ms", type=float, default=0.0, help="uniform +- this, added to the delay")
    p.add_argument("--drop", type=_parse_drop, action="append", default=[])
    p.add_argument("--blackout", action="append", default=[], metavar="START:DURATION")
    p.add_argument("--blackout-on", type=_parse_trigger, action="append", default=[])
    p.add_argument(
        "--baud", type=positive_number(int), default=None, help="BAUD / 10 bytes/s each way (8N1 serial)"
    )
    p.add_argument(
        "--bandwidth-Bps", type=positive_number(float), default=None, help="bytes per second each way"
    )
    p.add_argument("--bandwidth-Bps-up", type=positive_number(float), default=None)
    p.add_argument("--bandwidth-Bps-down", type=positive_number(float), default=None)
    p.add_argument(
        "--queue-bytes",
        type=positive_number(int),
        default=DEFAULT_QUEUE_BYTES,
        help=f"each direction's queue in front of the bandwidth limit (at least {MAX_FRAME_BYTES})",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--exit-on-eof", action="store_true")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the proxy."""
    p = build_parser()
    args = p.parse_args(argv)
    if args.baud is not None and args.bandwidth_Bps is not None:
        p.error("--baud and --bandwidth-Bps say the same thing: give one")
    if args.queue_bytes < MAX_FRAME_BYTES:
        p.error(f"--queue-bytes must hold one frame: at least {MAX_FRAME_BYTES}, got {args.queue_bytes}")
    if args.baud is not None:
        args.bandwidth_Bps = args.baud / BITS_PER_BYTE_8N1

    def direction(which: str) -> Direction:
        def pick(name: str) -> float:
            v = getattr(args, f"{name}_{which}")
            return float(getattr(args, name) if v is None else v)

        rate = getattr(args, f"bandwidth_Bps_{which}")
        rate = args.bandwidth_Bps if rate is None else rate
        return Direction(
            limit=None if rate is None else ByteRateLimiter(rate, args.queue_bytes),
            loss=pick("loss"),
            delay_s=args.delay_ms / 1000.0,
            jitter_s=args.jitter_ms / 1000.0,
            dup=pick("dup"),
            reorder=pick("reorder"),
            corrupt=pick("corrupt"),
        )

    blackouts = []
    for text in args.blackout:
        start, _, dur = text.partition(":")
        blackouts.append((float(start), float(dur)))
    proxy = FaultProxy(
        args.listen,
        args.target,
        direction("up"),
        direction("down"),
        seed=args.seed,
        drops=args.drop,
        blackouts=blackouts,
        triggers=args.blackout_on,
    )
    for sock in (proxy.client_sock, proxy.target_sock):
        sock.setblocking(False)

    def stop(*_: object) -> None:
        proxy.stop = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    host, port = proxy.client_sock.getsockname()
    print(f"faultproxy ready: listen={host}:{port} target={args.target[0]}:{args.target[1]}", flush=True)
    proxy.run(0 if args.exit_on_eof else None)
    print(json.dumps(proxy.counters()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
