"""The Supervisor against heartbeats that really arrive over loopback UDP (a VehicleLink reading a socket).

It checks each heartbeat once per expectation; these tests make sure that remembering a passed heartbeat
never hides a changed expectation or a new heartbeat.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import pytest

from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.mavcodec import pack
from perimeter_mav.mavwire import mavlink2 as M
from perimeter_mav.runner.supervision import (
    FENCE_BREACHED,
    MODE_CHANGED,
    VEHICLE_DISARMED,
    SupervisionError,
    Supervisor,
)

GUIDED, LOITER = 4, 5  # ArduCopter custom modes


class _Vehicle:
    """A socket that sends ArduCopter heartbeats to the link."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.port = port
        self.mav = M.MAVLink(None, srcSystem=1, srcComponent=1)

    def send(self, link: VehicleLink, msg: object) -> None:
        """One frame to the link, read at once."""
        frame = pack(msg, self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendto(frame, ("127.0.0.1", self.port))
        link.wait(0.05)

    def heartbeat(self, link: VehicleLink, *, armed: bool, custom_mode: int) -> None:
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        msg = M.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base, custom_mode, M.MAV_STATE_ACTIVE, 3
        )
        frame = pack(msg, self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        before = link.heartbeat
        self.sock.sendto(frame, ("127.0.0.1", self.port))
        deadline = time.monotonic() + 2.0
        while link.heartbeat is before and time.monotonic() < deadline:
            link.wait(0.01)
        assert link.heartbeat is not before, "the heartbeat did not arrive"


def _flying_in_guided(link: VehicleLink, vehicle: _Vehicle) -> Supervisor:
    """A supervisor that expects the vehicle armed in GUIDED, and a heartbeat that shows it so (passed)."""
    sup = Supervisor()
    sup.watch("defender", link)
    vehicle.heartbeat(link, armed=True, custom_mode=GUIDED)
    sup.expect("defender", armed=True, modes={"GUIDED"})
    sup.check()
    return sup


@pytest.fixture
def link_and_vehicle(udp_port: int) -> Iterator[tuple[VehicleLink, _Vehicle]]:
    link = VehicleLink(f"udpin:127.0.0.1:{udp_port}", name="defender")
    vehicle = _Vehicle(udp_port)
    try:
        yield link, vehicle
    finally:
        link.close()
        vehicle.sock.close()


def test_a_changed_expectation_is_checked_against_the_same_heartbeat(
    link_and_vehicle: tuple[VehicleLink, _Vehicle],
) -> None:
    link, vehicle = link_and_vehicle
    sup = _flying_in_guided(link, vehicle)
    sup.check()  # the same heartbeat passes again
    sup.expect("defender", modes={"LOITER"})  # no new heartbeat: the one that passed must be checked again
    with pytest.raises(SupervisionError) as err:
        sup.check()
    assert err.value.event == MODE_CHANGED and "GUIDED" in str(err.value)
    sup.allow_mode("defender", "GUIDED")
    sup.check()


def test_a_new_heartbeat_is_checked(link_and_vehicle: tuple[VehicleLink, _Vehicle]) -> None:
    link, vehicle = link_and_vehicle
    sup = _flying_in_guided(link, vehicle)
    vehicle.heartbeat(link, armed=True, custom_mode=LOITER)  # a pilot (or a failsafe) switched modes
    with pytest.raises(SupervisionError) as err:
        sup.check()
    assert err.value.event == MODE_CHANGED
    vehicle.heartbeat(link, armed=False, custom_mode=GUIDED)
    with pytest.raises(SupervisionError) as err:
        sup.check()
    assert err.value.event == VEHICLE_DISARMED
    sup.release()
    sup.check()  # handed back: nothing is expected any more


def test_a_fence_status_breach_names_a_fence_text_never_an_unrelated_one(
    link_and_vehicle: tuple[VehicleLink, _Vehicle],
) -> None:
    # real ArduCopter SITL: FENCE_STATUS breached arrives before "Polygon fence breached", and the newest
    # STATUSTEXT then may be an EKF message: it is not the autopilot's words about the breach
    link, vehicle = link_and_vehicle
    sup = _flying_in_guided(link, vehicle)
    sup.watch_fence("defender")
    vehicle.send(link, M.MAVLink_statustext_message(6, b"EKF3 IMU1 MAG0 in-flight yaw alignment complete"))
    vehicle.send(link, M.MAVLink_fence_status_message(1, 1, M.FENCE_BREACH_BOUNDARY, 1000, 0))
    with pytest.raises(SupervisionError) as err:
        sup.check()
    assert err.value.event == FENCE_BREACHED
    assert "FENCE_STATUS breach (boundary, breach 1)" in str(err.value)
    assert "EKF3" not in str(err.value)
    vehicle.send(link, M.MAVLink_statustext_message(5, b"Fence breach: boundary"))
    with pytest.raises(SupervisionError) as err:
        sup.check()
    assert '"Fence breach: boundary"' in str(err.value)


@pytest.mark.parametrize("report", ["fence_status", "sys_status", "text"])
def test_a_quiet_fence_is_checked_again_when_a_new_report_arrives(
    report: str, link_and_vehicle: tuple[VehicleLink, _Vehicle]
) -> None:
    # the supervisor remembers the fence reports it found quiet (it checks every tick): a new one of each
    # kind must be read again, and one that is still quiet passes
    link, vehicle = link_and_vehicle
    sup = _flying_in_guided(link, vehicle)
    sup.watch_fence("defender")
    fence_bit = M.MAV_SYS_STATUS_GEOFENCE

    def sys_status(healthy: bool) -> object:
        health = fence_bit if healthy else 0
        return M.MAVLink_sys_status_message(
            fence_bit, fence_bit, health, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0
        )

    vehicle.send(link, M.MAVLink_fence_status_message(0, 0, M.FENCE_BREACH_NONE, 0, 0))
    vehicle.send(link, sys_status(True))
    sup.check()
    sup.check()  # the same quiet reports pass again
    vehicle.send(link, M.MAVLink_fence_status_message(0, 0, M.FENCE_BREACH_NONE, 0, 0))
    sup.check()  # a new one that is still quiet passes too
    if report == "fence_status":
        vehicle.send(link, M.MAVLink_fence_status_message(1, 1, M.FENCE_BREACH_BOUNDARY, 1000, 0))
    elif report == "sys_status":
        vehicle.send(link, sys_status(False))
    else:
        vehicle.send(link, M.MAVLink_statustext_message(M.MAV_SEVERITY_NOTICE, b"Polygon fence breached"))
    with pytest.raises(SupervisionError) as err:
        sup.check()
    assert err.value.event == FENCE_BREACHED
