"""One MAVLink connection's bytes: the transport, the codec (and signing), taps, deferred frames.

:class:`MavlinkChannel` knows frames, not vehicles: it sends messages (framed by
:mod:`perimeter_mav.mavcodec`, numbered with the codec's sequence number), keeps frames that wait for the
next datagram (lockstep: a tick's position target rides in its advance's datagram), hands every frame in or
out to the taps (.tlog writers, the ground-station router), and turns received datagrams into decoded
messages: a malformed frame is counted and dropped, and a UDP datagram that ends inside a frame resets the
parser so that it cannot swallow the next one. What the messages mean is
:class:`~perimeter_mav.link.telemetry_state.TelemetryState`'s.
"""

from __future__ import annotations

import collections
import contextlib
import selectors
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from perimeter_mav.link.endpoint import Endpoint, Transport, open_transport
from perimeter_mav.link.errors import LinkLostError
from perimeter_mav.mavcodec import FastMAVLink, FrameEncoder
from perimeter_mav.mavcodec import pack as pack_frame
from perimeter_mav.mavwire import SIGNING_EPOCH_UNIX_S, signing_key_from_text
from perimeter_mav.mavwire import mavlink2 as M

Message = Any  # pymavlink's MAVLink_message: the library is untyped, so its fields are Any
Tap = Callable[[str, bytes, float], None]  # ("rx" / "tx", bytes, time.time())

MAX_DATAGRAM_BYTES = 1400  # deferred frames share a datagram with the next message up to this size


@dataclass(slots=True)
class LinkCounters:
    """Traffic statistics."""

    rx_messages: int = 0
    rx_bad: int = 0
    rx_bad_signature: int = 0  # frames whose signature does not match our key
    rx_signed: int = 0  # signed frames (counted whether or not we have a key)
    rx_duplicate: int = 0  # frames dropped as repeats (lockstep replays, duplicated datagrams)
    rx_stale_position: int = 0  # LOCAL_POSITION_NED older than the newest one (reordered)
    tx_messages: int = 0
    rx_bytes: int = 0  # every byte received (frames, and whatever else arrived)
    tx_bytes: int = 0  # every byte of the frames sent (deferred ones when they are handed over)
    statustext: list[str] = field(default_factory=list)


class MavlinkChannel:
    """The bytes of one MAVLink connection (see the module docstring)."""

    def __init__(
        self,
        endpoint: Endpoint,
        *,
        name: str,
        counters: LinkCounters,
        source_system: int,
        source_component: int,
        signing_key: str | None,
        clock: Callable[[], float],
    ) -> None:
        """Open the endpoint's transport; with ``signing_key``, sign every frame sent and check those read."""
        self.name = name
        self.endpoint = endpoint
        self.counters = counters
        self.clock = clock
        self.transport: Transport = open_transport(endpoint)
        self.mav = FastMAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self.mav.robust_parsing = True
        self.signing = bool(signing_key)
        if signing_key:
            self.mav.signing.secret_key = signing_key_from_text(signing_key)
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 1
            self.mav.signing.timestamp = int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)
        #: called with every frame in or out: (``"rx"`` / ``"tx"``, bytes, time.time()); .tlog writers, routers
        self.taps: list[Tap] = []
        self.received: collections.deque[bytes] = collections.deque()  # datagrams read, not decoded yet
        self._outbox: list[bytes] = []
        self._selector = selectors.DefaultSelector()
        self._selector.register(self.transport.fileno(), selectors.EVENT_READ)

    def close(self) -> None:
        """Close the transport (deferred frames are sent first)."""
        with contextlib.suppress(OSError):
            self.flush()
        self._selector.close()
        self.transport.close()

    def fileno(self) -> int:
        """Descriptor for an outer selectors loop."""
        return self.transport.fileno()

    # ----------------------------------------------------------------- out
    def send(self, msg: Message, *, defer: bool = False) -> float:
        """Encode and send one message; returns the clock after it left the socket.

        ``defer``: keep the frame and send it in front of the next message sent without ``defer``, in the
        same datagram (the lockstep driver's advance carries the tick's position target that way: one
        datagram, one wake-up of the vehicle, instead of two).
        """
        return self._send_frame(pack_frame(msg, self.mav), defer)

    def send_encoded(self, enc: FrameEncoder, wire: tuple[Any, ...], *, defer: bool = False) -> float:
        """``send`` of the message with these field values (wire order), framed without a message object."""
        if enc.usable(self.mav):
            return self._send_frame(enc.frame(self.mav, *wire), defer)
        return self.send(enc.message(wire), defer=defer)  # a signed link: pymavlink signs it

    def _send_frame(self, buf: bytes, defer: bool) -> float:
        """Send (or, with ``defer``, keep) one frame numbered with ``mav.seq``; the number moves on."""
        self.mav.seq = (self.mav.seq + 1) % 256
        counters = self.counters
        counters.tx_messages += 1
        counters.tx_bytes += len(buf)
        if self.taps:
            self._tap("tx", buf)
        if defer:
            self._outbox.append(buf)
            return self.clock()
        queued = self._take_outbox()
        if queued and len(queued) + len(buf) <= MAX_DATAGRAM_BYTES:
            buf = queued + buf
        elif queued:
            self.transport.send(queued)
        self.transport.send(buf)
        return self.clock()

    def send_raw(self, frame: bytes) -> None:
        """Send a frame someone else encoded (a ground station's, through a router) as it is; taps see it."""
        self.transport.send(frame)
        self.counters.tx_bytes += len(frame)
        if self.taps:
            self._tap("tx", frame)

    def _tap(self, direction: str, data: bytes) -> None:
        """Hand ``data`` to every tap (a .tlog writer), stamped with the wall clock now."""
        now = time.time()
        for tap in self.taps:
            tap(direction, data, now)

    def flush(self) -> None:
        """Send the deferred frames now (nothing if there are none)."""
        queued = self._take_outbox()
        if queued:
            self.transport.send(queued)

    def _take_outbox(self) -> bytes:
        """The deferred frames, in order, as one buffer (empty if none); the outbox is empty after."""
        if not self._outbox:  # the common case, on every send: no join, no clear
            return b""
        queued = b"".join(self._outbox)
        self._outbox.clear()
        return queued

    # ----------------------------------------------------------------- in
    def receive(self) -> None:
        """Read every datagram (or stream chunk) that is ready into :attr:`received`."""
        try:
            self.received.extend(self.transport.recv_all())
        except ConnectionError as exc:  # a TCP autopilot closed the connection
            raise LinkLostError(f"{self.name}: {exc} ({self.endpoint})", vehicle=self.name) from None

    def decode(self, chunk: bytes) -> list[Message]:
        """The messages of one received chunk (taps see it first); BAD_DATA entries are left for the caller.

        A chunk the parser chokes on is counted and dropped; a UDP datagram that ended inside a frame
        leaves no rest behind (it would swallow the next datagram).
        """
        self.counters.rx_bytes += len(chunk)
        if self.taps:
            self._tap("rx", chunk)
        try:
            msgs: list[Message] = self.mav.parse_buffer(chunk) or []
        except Exception:  # a malformed frame: counted and dropped, the parser is reset
            self.counters.rx_bad += 1
            self._reset_parser()
            return []
        if self.transport.datagrams and self.mav.buf_len() > 0:
            self.counters.rx_bad += 1
            self._reset_parser()
        return msgs

    def count_bad(self, msg: Message) -> None:
        """Count one BAD_DATA entry of the parser: a signature that does not match our key, or garbage."""
        if "signature" in str(getattr(msg, "reason", "")).lower():
            self.counters.rx_bad_signature += 1
        else:
            self.counters.rx_bad += 1

    def _reset_parser(self) -> None:
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = M.HEADER_LEN_V1 + 2

    def select(self, timeout_s: float) -> None:
        """Block until something is ready to read or ``timeout_s`` passed."""
        self._selector.select(timeout_s)
