"""VehicleLink over the other transports and with MAVLink 2 signing, against a real perimeter-sim."""

from __future__ import annotations

import selectors
import socket
import threading

import pytest

from perimeter_mav.link import SigningError, VehicleLink
from perimeter_mav.runner.processes import start_sim

pytestmark = pytest.mark.loopback


class TcpToUdpRelay:
    """A TCP server on 127.0.0.1 relaying one client's bytes to a UDP peer and back (like a telemetry bridge)."""

    def __init__(self, udp_port: int) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind(("127.0.0.1", 0))
        self.udp_peer = ("127.0.0.1", udp_port)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        self.server.settimeout(10)
        try:
            conn, _ = self.server.accept()
        except OSError:
            return
        sel = selectors.DefaultSelector()
        sel.register(conn, selectors.EVENT_READ, "tcp")
        sel.register(self.udp, selectors.EVENT_READ, "udp")
        with conn:
            while not self.stop.is_set():
                for key, _ in sel.select(0.1):
                    if key.data == "tcp":
                        data = conn.recv(65536)
                        if not data:
                            return
                        self.udp.sendto(data, self.udp_peer)
                    else:
                        data, _ = self.udp.recvfrom(65536)
                        conn.sendall(data)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        self.server.close()
        self.udp.close()


def test_link_over_tcp_sets_mode_and_arms():
    sim = start_sim("quad", ["--vehicle", "quad", "--autopilot", "ardupilot", "--speedup", "1"])
    relay = TcpToUdpRelay(sim.port)
    link = VehicleLink(f"tcp:127.0.0.1:{relay.port}", name="defender")
    try:
        link.connect(10.0)
        assert link.flavour == "ardupilot"
        link.set_mode("GUIDED")
        link.arm()
        assert link.heartbeat is not None and link.heartbeat.armed
    finally:
        link.close()
        relay.close()
        sim.stop()


def test_signed_vehicle_accepts_only_signed_commands():
    key = "perimeter-mav test passphrase"
    sim = start_sim(
        "quad", ["--vehicle", "quad", "--autopilot", "px4", "--speedup", "1", "--signing-key", key]
    )
    signed = VehicleLink(sim.url, name="signed", signing_key=key)
    unsigned = VehicleLink(sim.url, name="unsigned")
    try:
        signed.connect(10.0)
        signed.request_message(148)  # AUTOPILOT_VERSION: accepted and acknowledged
        unsigned.connect(10.0)  # it hears the (signed) heartbeats ...
        with pytest.raises(
            SigningError, match="--signing-key"
        ):  # ... its commands are dropped, and it says why
            unsigned.command_long(512, (148,), timeout_s=0.3, retries=1)
    finally:
        signed.close()
        unsigned.close()
        sim.stop()
