"""A serial radio on this machine: a pseudo-terminal pair bridged to a UDP MAVLink vehicle at a baud rate.

    python -m perimeter_mav.link.ptybridge --target 127.0.0.1:14560 [--baud 57600] [--queue-bytes 4096]

It opens a pty pair (``os.openpty``), sets its serial side raw at the baud rate (termios ``B57600``: a pty
itself moves bytes at any speed, so the rate is the bridge's), and prints one ready line
``ptybridge ready: device=/dev/pts/N target=HOST:PORT baud=B``. A client opens the device as a serial
port (``perimeter-mav play --defender serial:/dev/pts/N:57600``); what it writes goes to the target as UDP
datagrams, one MAVLink frame each (the byte stream is cut at frame boundaries, as a radio's MAVLink framing
does), and the target's datagrams come back as bytes. Each direction carries BAUD / 10 bytes a second behind
a queue of ``--queue-bytes`` with tail drop: the fault proxy's
:class:`~perimeter_mav.link.faultproxy.ByteRateLimiter`. On SIGTERM / SIGINT / end of stdin with
``--exit-on-eof`` it prints one JSON line of counters per direction (``up``: client -> target) and exits 0.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import os
import selectors
import signal
import socket
import sys
import termios
import time
import tty
from dataclasses import dataclass, field

from perimeter_mav.link.faultproxy import (
    BITS_PER_BYTE_8N1,
    DEFAULT_QUEUE_BYTES,
    MAX_FRAME_BYTES,
    ByteRateLimiter,
    RateMeter,
    parse_hostport,
    positive_number,
)

_STX_V1, _STX_V2 = 0xFE, 0xFD
_IFLAG_SIGNED = 0x01
_SIGNATURE_LEN = 13


def split_frames(buf: bytearray) -> tuple[list[bytes], int]:
    """The whole MAVLink frames at the front of ``buf`` (bytes before a start marker are skipped).

    Returns the frames and how many bytes of ``buf`` they (and the skipped bytes) took; the rest is a frame
    not complete yet.
    """
    frames: list[bytes] = []
    i, n = 0, len(buf)
    while i < n:
        stx = buf[i]
        if stx not in (_STX_V1, _STX_V2):
            i += 1  # noise between frames
            continue
        if n - i < 3:
            break
        if stx == _STX_V2:
            size = buf[i + 1] + 12 + (_SIGNATURE_LEN if buf[i + 2] & _IFLAG_SIGNED else 0)
        else:
            size = buf[i + 1] + 8
        if n - i < size:
            break
        frames.append(bytes(buf[i : i + size]))
        i += size
    return frames, i


@dataclass(slots=True)
class _Way:
    """One direction: its limit, and what waits to go out (through time, data), in order."""

    limit: ByteRateLimiter
    offered: RateMeter = field(default_factory=RateMeter)
    waiting: collections.deque[tuple[float, bytes]] = field(default_factory=collections.deque)
    sent: int = 0
    bytes_out: int = 0

    def offer(self, data: bytes, now: float) -> None:
        self.offered.add(len(data), now)
        through = self.limit.admit(len(data), now)
        if through is not None:
            self.waiting.append((through, data))

    def counters(self) -> dict[str, float]:
        return {
            "sent": self.sent,
            "bytes_in": self.offered.total,
            "bytes_out": self.bytes_out,
            "in_Bps_max": self.offered.max_Bps,
            "rate_Bps": self.limit.rate_Bps,
            "overflowed": self.limit.overflowed,
            "queue_max_bytes": self.limit.queue_max_bytes,
        }


class PtyBridge:
    """The pty pair, the UDP socket and the two directions (see the module docstring)."""

    def __init__(self, target: tuple[str, int], *, baud: int, queue_bytes: int) -> None:
        speed = getattr(termios, f"B{baud}", None)
        if speed is None:
            raise ValueError(f"baud rate {baud} is not a termios speed on this system")
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        attrs = termios.tcgetattr(self.slave)
        attrs[4] = attrs[5] = speed
        termios.tcsetattr(self.slave, termios.TCSANOW, attrs)
        os.set_blocking(self.master, False)
        self.device = os.ttyname(self.slave)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.target = target
        rate = baud / BITS_PER_BYTE_8N1
        self.up = _Way(ByteRateLimiter(rate, queue_bytes))
        self.down = _Way(ByteRateLimiter(rate, queue_bytes))
        self._from_client = bytearray()
        self.stop = False

    def _read_client(self, now: float) -> None:
        with contextlib.suppress(BlockingIOError, OSError):  # EIO: no client has the device open
            self._from_client += os.read(self.master, 4096)
        frames, used = split_frames(self._from_client)
        del self._from_client[:used]
        for frame in frames:
            self.up.offer(frame, now)

    def _read_target(self, now: float) -> None:
        for _ in range(256):
            try:
                data, _addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                return
            self.down.offer(data, now)

    def _flush(self, now: float) -> None:
        for way, send in ((self.up, self._send_target), (self.down, self._send_client)):
            while way.waiting and way.waiting[0][0] <= now:
                _, data = way.waiting.popleft()
                if send(data):
                    way.sent += 1
                    way.bytes_out += len(data)

    def _send_target(self, data: bytes) -> bool:
        try:
            self.sock.sendto(data, self.target)
        except OSError:
            return False
        return True

    def _send_client(self, data: bytes) -> bool:
        try:
            return os.write(self.master, data) == len(data)
        except OSError:  # the terminal's buffer is full: lost, as on a radio whose host does not read
            return False

    def run(self, eof_fd: int | None) -> None:
        """Serve until stopped."""
        sel = selectors.DefaultSelector()
        sel.register(self.master, selectors.EVENT_READ, "client")
        sel.register(self.sock, selectors.EVENT_READ, "target")
        if eof_fd is not None:
            sel.register(eof_fd, selectors.EVENT_READ, "eof")
        while not self.stop:
            now = time.monotonic()
            due = [w.waiting[0][0] for w in (self.up, self.down) if w.waiting]
            timeout = min(max(0.0, min(due) - now), 0.2) if due else 0.2
            for key, _ in sel.select(timeout):
                now = time.monotonic()
                if key.data == "eof":
                    if not os.read(eof_fd, 4096):  # type: ignore[arg-type]
                        self.stop = True
                elif key.data == "client":
                    self._read_client(now)
                else:
                    self._read_target(now)
            self._flush(time.monotonic())

    def counters(self) -> dict[str, dict[str, float]]:
        """What went each way."""
        return {"up": self.up.counters(), "down": self.down.counters()}

    def close(self) -> None:
        """Release the pty pair and the socket."""
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        self.sock.close()


def main(argv: list[str] | None = None) -> int:
    """Run the bridge."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--target", type=parse_hostport, required=True, help="the vehicle's UDP address HOST:PORT")
    p.add_argument(
        "--baud", type=positive_number(int), default=57600, help="the serial rate (BAUD / 10 bytes/s)"
    )
    p.add_argument("--queue-bytes", type=positive_number(int), default=DEFAULT_QUEUE_BYTES)
    p.add_argument("--exit-on-eof", action="store_true")
    args = p.parse_args(argv)
    if args.queue_bytes < MAX_FRAME_BYTES:
        p.error(f"--queue-bytes must hold one frame: at least {MAX_FRAME_BYTES}, got {args.queue_bytes}")
    try:
        bridge = PtyBridge(args.target, baud=args.baud, queue_bytes=args.queue_bytes)
    except ValueError as exc:
        p.error(str(exc))

    def stop(*_: object) -> None:
        bridge.stop = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    host, port = args.target
    print(f"ptybridge ready: device={bridge.device} target={host}:{port} baud={args.baud}", flush=True)
    try:
        bridge.run(0 if args.exit_on_eof else None)
    finally:
        bridge.close()
    print(json.dumps(bridge.counters()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
