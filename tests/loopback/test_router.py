"""The ground-station router over real loopback sockets: two raw-socket "vehicles", a raw-socket "GCS".

Each vehicle is a UDP socket the runner's VehicleLink talks to (udpout), the ground station a UDP socket the
router sends to (udpout) and hears from. No processes: what is checked is the routing itself.
"""

from __future__ import annotations

import socket
import time

import pytest

from perimeter_mav.link.router import GcsRouter
from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.mavwire import mavlink2 as M

pytestmark = pytest.mark.loopback


class RawEnd:
    """One UDP socket on 127.0.0.1 with a MAVLink codec: a vehicle or a ground station."""

    def __init__(self, sysid: int, compid: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.peer: tuple[str, int] | None = None

    def send(self, msg, to: tuple[str, int] | None = None) -> None:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendto(buf, to or self.peer)

    def recv(self, timeout_s: float = 0.3) -> list:
        out = []
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                data, addr = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            self.peer = addr
            out += self.mav.parse_buffer(data) or []
        return out

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def setup():
    vehicles = {1: RawEnd(1, 1), 2: RawEnd(2, 1)}
    gcs = RawEnd(255, 230)
    links = [VehicleLink(f"udpout:127.0.0.1:{v.port}", name=f"v{s}") for s, v in vehicles.items()]
    lines: list[str] = []
    router = GcsRouter(f"udpout:127.0.0.1:{gcs.port}", links, log=lines.append)
    try:
        for link, v in zip(links, vehicles.values(), strict=True):
            link.send_gcs_heartbeat()  # the vehicle learns the link's address
            v.recv(0.1)
            v.send(v.mav.heartbeat_encode(2, 3, 0, 0, 4))
        for link in links:
            link.wait_until(lambda lk=link: lk.heartbeat, 2.0, "heartbeat")
        router.flush()
        yield vehicles, gcs, links, router, lines
    finally:
        router.close()
        for link in links:
            link.close()
        for end in (*vehicles.values(), gcs):
            end.close()


def pump(links, router, rounds: int = 10) -> None:
    for _ in range(rounds):
        for link in links:
            link.pump()
        router.poll()
        router.flush()
        time.sleep(0.01)


def test_vehicles_mirrored_and_gcs_frames_routed_by_target(setup):
    vehicles, gcs, links, router, _ = setup
    got = gcs.recv()
    assert {m.get_srcSystem() for m in got if m.get_type() == "HEARTBEAT"} == {1, 2}
    # a mode change for system 2 reaches vehicle 2 only; a broadcast reaches both
    gcs.send(gcs.mav.command_long_encode(2, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 5, 0, 0, 0, 0, 0))
    gcs.send(gcs.mav.param_request_list_encode(0, 0))
    pump(links, router)
    v1, v2 = vehicles[1].recv(), vehicles[2].recv()
    assert [m.get_type() for m in v2 if m.get_srcComponent() == 230] == ["COMMAND_LONG", "PARAM_REQUEST_LIST"]
    assert [m.get_type() for m in v1 if m.get_srcComponent() == 230] == ["PARAM_REQUEST_LIST"]
    assert router.counters.routed == {1: 1, 2: 2}
    # the frame arrives as the ground station made it (its ids and sequence number)
    cmd = next(m for m in v2 if m.get_type() == "COMMAND_LONG")
    assert (cmd.get_srcSystem(), cmd.get_srcComponent(), cmd.get_seq()) == (255, 230, 0)


def test_answers_go_where_they_belong(setup):
    vehicles, gcs, links, router, _ = setup
    gcs.recv()
    v2 = vehicles[2]
    # the vehicle answers the ground station and the runner on the same link
    v2.send(M.MAVLink_command_ack_message(176, 0, 0, 0, 255, 230))  # for the GCS
    v2.send(M.MAVLink_command_ack_message(176, 4, 0, 0, 255, 190))  # for the runner
    pump(links, router)
    acks = [m for m in gcs.recv() if m.get_type() == "COMMAND_ACK"]
    assert [(a.target_component, a.result) for a in acks] == [(230, 0)]  # the runner's ACK not mirrored
    assert [a.result for a in links[1].acks[176]] == [4]  # the runner's link took only its own
    assert router.counters.dropped["addressed_to_runner"] == 1


def test_heartbeats_and_rate_requests_stay_off_the_game_link(setup):
    vehicles, gcs, links, router, lines = setup
    gcs.recv()
    gcs.send(gcs.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 4))
    gcs.send(gcs.mav.request_data_stream_encode(1, 1, M.MAV_DATA_STREAM_ALL, 4, 1))
    gcs.send(gcs.mav.command_long_encode(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 32, 250000, 0, 0, 0, 0, 0))
    gcs.send(gcs.mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 242, 0, 0, 0, 0, 0, 0))
    pump(links, router)
    from_gcs = [m for m in vehicles[1].recv() if m.get_srcComponent() == 230]
    assert [(m.get_type(), m.command) for m in from_gcs] == [("COMMAND_LONG", M.MAV_CMD_REQUEST_MESSAGE)]
    assert router.counters.dropped == {"gcs_heartbeat": 1, "stream_rate_request": 2}
    assert sum("stream rates" in ln for ln in lines) == 1  # said once


def test_same_system_id_on_both_vehicles_is_not_guessed(tmp_path):
    vehicles = [RawEnd(1, 1), RawEnd(1, 1)]
    gcs = RawEnd(255, 230)
    links = [VehicleLink(f"udpout:127.0.0.1:{v.port}", name=f"v{i}") for i, v in enumerate(vehicles)]
    lines: list[str] = []
    router = GcsRouter(f"udpout:127.0.0.1:{gcs.port}", links, log=lines.append)
    try:
        for link, v in zip(links, vehicles, strict=True):
            link.send_gcs_heartbeat()
            v.recv(0.1)
            v.send(v.mav.heartbeat_encode(2, 3, 0, 0, 4))
            link.wait_until(lambda lk=link: lk.heartbeat, 2.0, "heartbeat")
        router.flush()
        gcs.recv()
        gcs.send(gcs.mav.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 5, 0, 0, 0, 0, 0))
        pump(links, router)
        assert not any(m.get_srcComponent() == 230 for v in vehicles for m in v.recv())
        assert router.counters.dropped == {"ambiguous_sysid": 1}
        assert any("both vehicles are system 1" in ln for ln in lines)
    finally:
        router.close()
        for link in links:
            link.close()
        for end in (*vehicles, gcs):
            end.close()
