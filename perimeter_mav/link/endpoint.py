"""MAVLink endpoints in the URL forms MAVLink users know, and their transports.

Accepted forms (as pymavlink / MAVProxy spell them):

- ``udpin:HOST:PORT`` -- listen on HOST:PORT; reply to whoever sent the last datagram (a GCS port,
  e.g. PX4 SITL pushing to ``udpin:127.0.0.1:14540``). ``udp:`` is an alias.
- ``udpout:HOST:PORT`` -- send to HOST:PORT from an ephemeral local port (e.g. ``perimeter-sim``, which
  answers every peer that sends it a datagram, or ArduPilot SITL's ``--out``).
- ``tcp:HOST:PORT`` -- connect to a TCP server (ArduPilot SITL: ``tcp:127.0.0.1:5760``).
- ``serial:/dev/ttyUSB0:57600`` or a bare ``/dev/ttyACM0[:BAUD]`` -- a serial port (default 57600 baud).
"""

from __future__ import annotations

import contextlib
import errno
import os
import socket
from dataclasses import dataclass
from typing import Literal

Kind = Literal["udpin", "udpout", "tcp", "serial"]

ACCEPTED_FORMS = "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, serial:DEVICE[:BAUD] or /dev/...[:BAUD]"


class EndpointError(ValueError):
    """An endpoint URL that cannot be used; names the URL and the accepted forms."""

    def __init__(self, url: str, why: str) -> None:
        self.url = url
        super().__init__(f"endpoint {url!r}: {why} (accepted: {ACCEPTED_FORMS})")


@dataclass(frozen=True, slots=True)
class Endpoint:
    """A parsed endpoint URL."""

    kind: Kind
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 57600

    def __str__(self) -> str:
        """The URL form."""
        if self.kind == "serial":
            return f"serial:{self.device}:{self.baud}"
        return f"{self.kind}:{self.host}:{self.port}"


def parse_endpoint(url: str) -> Endpoint:
    """Parse an endpoint URL; raises :class:`EndpointError` naming what is wrong."""
    text = url.strip()
    if text.startswith("/dev/") or text.startswith("serial:"):
        rest = text.removeprefix("serial:")
        device, _, baud_text = rest.partition(":")
        if not device:
            raise EndpointError(url, "no serial device")
        baud = 57600
        if baud_text:
            if not baud_text.isdigit() or int(baud_text) <= 0:
                raise EndpointError(url, f"baud rate {baud_text!r} is not a positive integer")
            baud = int(baud_text)
        return Endpoint("serial", device=device, baud=baud)
    scheme, sep, rest = text.partition(":")
    if not sep:
        raise EndpointError(url, "no scheme")
    scheme = {"udp": "udpin"}.get(scheme, scheme)
    if scheme not in ("udpin", "udpout", "tcp"):
        raise EndpointError(url, f"unknown scheme {scheme!r}")
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host:
        raise EndpointError(url, "expected HOST:PORT")
    if not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise EndpointError(url, f"port {port_text!r} is not in 1..65535")
    return Endpoint(scheme, host=host, port=int(port_text))  # type: ignore[arg-type]


class Transport:
    """A byte transport: ``fileno`` for selectors, ``send``, ``recv_all`` (non-blocking), ``close``.

    ``refused`` counts the peer's "nothing listens here" answers (ICMP port unreachable on UDP).
    ``datagrams``: every chunk is a whole datagram (UDP), so a frame never continues into the next chunk.
    """

    refused: int = 0
    datagrams: bool = False

    def fileno(self) -> int:
        """The descriptor to wait on."""
        raise NotImplementedError

    def send(self, data: bytes) -> None:
        """Send one frame (best effort; a full buffer or unreachable peer is not an error)."""
        raise NotImplementedError

    def recv_all(self) -> list[bytes]:
        """Every chunk that is ready now (possibly none)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the descriptor."""
        raise NotImplementedError


class UdpTransport(Transport):
    """UDP, either bound (``udpin``, replying to the last sender) or sending to a fixed peer (``udpout``)."""

    datagrams = True

    def __init__(self, ep: Endpoint) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.peer: tuple[str, int] | None = None
        if ep.kind == "udpin":
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind((ep.host, ep.port))
        else:
            self.peer = (socket.gethostbyname(ep.host), ep.port)
            self.sock.bind(("127.0.0.1" if self.peer[0].startswith("127.") else "0.0.0.0", 0))
            # connected: only the peer's datagrams are read, and "port unreachable" answers surface as
            # ECONNREFUSED (counted in ``refused``) instead of being dropped silently
            self.sock.connect(self.peer)
        self.fixed_peer = ep.kind == "udpout"
        self.sock.setblocking(False)

    def fileno(self) -> int:
        """The socket's descriptor."""
        return self.sock.fileno()

    def send(self, data: bytes) -> None:
        """Send to the peer (nothing to send to yet on ``udpin`` before the first datagram)."""
        if self.peer is None:
            return
        try:
            if self.fixed_peer:
                self.sock.send(data)
            else:
                self.sock.sendto(data, self.peer)
        except BlockingIOError:
            pass
        except ConnectionRefusedError:
            self.refused += 1
        except OSError as exc:
            if exc.errno not in (errno.ENOBUFS, errno.EHOSTUNREACH, errno.ENETUNREACH):
                raise

    def recv_all(self) -> list[bytes]:
        """Drain the socket."""
        out: list[bytes] = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except ConnectionRefusedError:
                self.refused += 1
                continue
            if not self.fixed_peer:
                self.peer = addr
            out.append(data)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


class TcpTransport(Transport):
    """A TCP client stream."""

    def __init__(self, ep: Endpoint, timeout_s: float = 5.0) -> None:
        self.sock = socket.create_connection((ep.host, ep.port), timeout=timeout_s)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.setblocking(False)

    def fileno(self) -> int:
        """The socket's descriptor."""
        return self.sock.fileno()

    def send(self, data: bytes) -> None:
        """Send all bytes (blocking briefly if the buffer is full)."""
        self.sock.setblocking(True)
        try:
            self.sock.sendall(data)
        finally:
            self.sock.setblocking(False)

    def recv_all(self) -> list[bytes]:
        """Everything readable now; an orderly close raises ConnectionError."""
        out: list[bytes] = []
        while True:
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                return out
            if not data:
                raise ConnectionError("TCP peer closed the connection")
            out.append(data)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


class SerialTransport(Transport):
    """A raw serial port (termios, no extra dependency)."""

    def __init__(self, ep: Endpoint) -> None:
        import termios
        import tty

        self.fd = os.open(ep.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self.fd)
        attrs = termios.tcgetattr(self.fd)
        speed = getattr(termios, f"B{ep.baud}", None)
        if speed is None:
            os.close(self.fd)
            raise EndpointError(str(ep), f"baud rate {ep.baud} is not supported by this system")
        attrs[4] = attrs[5] = speed
        termios.tcsetattr(self.fd, termios.TCSANOW, attrs)

    def fileno(self) -> int:
        """The device's descriptor."""
        return self.fd

    def send(self, data: bytes) -> None:
        """Write the frame."""
        with contextlib.suppress(BlockingIOError):
            os.write(self.fd, data)

    def recv_all(self) -> list[bytes]:
        """Everything readable now."""
        out: list[bytes] = []
        while True:
            try:
                data = os.read(self.fd, 4096)
            except BlockingIOError:
                return out
            if not data:
                return out
            out.append(data)

    def close(self) -> None:
        """Close the device."""
        os.close(self.fd)


def open_transport(ep: Endpoint) -> Transport:
    """Open the transport for an endpoint."""
    try:
        if ep.kind in ("udpin", "udpout"):
            return UdpTransport(ep)
        if ep.kind == "tcp":
            return TcpTransport(ep)
        return SerialTransport(ep)
    except OSError as exc:
        raise EndpointError(str(ep), f"cannot open: {exc.strerror or exc}") from None
