"""MAVProxy (pip ``mavproxy``) flies the simulated ArduPilot Copter and PX4 quad, driven through stdin.

``--cmd`` lines run before the first heartbeat (see ECOSYSTEM-NOTES), so the test writes commands to
MAVProxy's stdin once it reports the vehicle online (``tests/clients/mavproxy_proc.py``). MAVProxy runs in
its own process group, which is killed at the end. Where the vehicle went is checked from the vehicle's own
telemetry (``--out`` to a listener of the test), not from MAVProxy's console.
"""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from tests.clients.mavproxy_proc import MAVPROXY, MavProxy
from tests.conftest import free_udp_port

pytestmark = [pytest.mark.clients, pytest.mark.loopback]


class Listener:
    """Receives the vehicle's ``--out`` stream and keeps the latest of each message type."""

    def __init__(self) -> None:
        self.port = free_udp_port()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", self.port))
        self.sock.setblocking(False)
        self.codec = mav.MAVLink(None)
        self.codec.robust_parsing = True
        self.latest: dict[str, object] = {}

    def pump(self) -> None:
        """Drain what has arrived (never blocks for long: the stream is continuous)."""
        for _ in range(1000):
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                time.sleep(0.02)
                return
            for m in self.codec.parse_buffer(data) or []:
                self.latest[m.get_type()] = m

    def wait_param(self, name: str, value: float, timeout_s: float) -> None:
        """Wait for the vehicle's PARAM_VALUE echo of ``name`` = ``value``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.pump()
            pv = self.latest.get("PARAM_VALUE")
            if pv is not None and pv.param_id == name and abs(pv.param_value - value) < 1e-6:
                return
        raise AssertionError(f"no PARAM_VALUE {name}={value}")

    def wait_position(self, target, tol_m: float, timeout_s: float, mp: MavProxy):
        """Wait until LOCAL_POSITION_NED is within ``tol_m`` of ``target`` and nearly still."""
        deadline = time.monotonic() + timeout_s
        lp = None
        while time.monotonic() < deadline:
            self.pump()
            mp.read()
            lp = self.latest.get("LOCAL_POSITION_NED")
            if lp is not None:
                err = max(abs(a - b) for a, b in zip((lp.x, lp.y, lp.z), target, strict=True))
                if err < tol_m and abs(lp.vx) + abs(lp.vy) + abs(lp.vz) < 0.3:
                    return lp
        raise AssertionError(f"vehicle did not reach {target}: {lp}\n{mp.output[-2000:]}")


@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy not installed")
@pytest.mark.parametrize("autopilot", ["ardupilot", pytest.param("px4", marks=pytest.mark.extended)])
def test_mavproxy_arm_takeoff_goto(start_sim, tmp_path, autopilot):
    lis = Listener()
    sp = start_sim("--autopilot", autopilot, "--speedup", "3", "--out", f"127.0.0.1:{lis.port}")
    mp = MavProxy(f"udpout:127.0.0.1:{sp.port}", tmp_path)
    try:
        mp.wait_for("online system 1", 30)
        mp.wait_for("GPS lock", 15)
        if autopilot == "ardupilot":
            mp.send("mode guided")
            mp.wait_for("Mode GUIDED", 10)
        else:
            mp.wait_for("parameters", 20)  # PARAM_SET needs the list first
            mp.send("param set MIS_TAKEOFF_ALT 5")
            lis.wait_param("MIS_TAKEOFF_ALT", 5.0, 10)  # the vehicle echoes PARAM_VALUE to every peer
        mp.send("arm throttle")
        mp.wait_for("COMPONENT_ARM_DISARM: ACCEPTED", 10)
        mp.send("takeoff 5")  # ArduPilot: 5 m above home; PX4: MIS_TAKEOFF_ALT (param7 is AMSL there)
        mp.wait_for("NAV_TAKEOFF: ACCEPTED", 10)
        lis.wait_position((0.0, 0.0, -5.0), 0.2, 15, mp)
        # 'guided LAT LON ALT' -> DO_REPOSITION, relative altitude (PX4 holds there in AUTO.LOITER)
        mp.send("guided -35.36310 149.16540 8")
        mp.wait_for("DO_REPOSITION: ACCEPTED", 10)
        from perimeter_mav.geo import GeoOrigin

        target = GeoOrigin(-35.363261, 149.165230, 584.0).to_ned(-35.36310, 149.16540, 584.0 + 8.0)
        lp = lis.wait_position(tuple(target), 0.3, 25, mp)
        out = mp.read()
        assert "parameters" in out  # the parameter list was fetched (FTP NAK -> PARAM_REQUEST_LIST)
        assert "breach" not in out.lower()
        hb = lis.latest["HEARTBEAT"]
        assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        if autopilot == "ardupilot":
            assert hb.custom_mode == 4  # GUIDED
            # 'position x y z' -> SET_POSITION_TARGET_LOCAL_NED in BODY_NED (offset along the heading)
            mp.send("position 4 0 0")
            lis.wait_position((lp.x + 4 * 0.99255, lp.y - 4 * 0.12187, lp.z), 0.3, 15, mp)
        else:
            assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER
    finally:
        mp.stop()
        lis.sock.close()


@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy not installed")
def test_mavproxy_signing_passphrase(start_sim, tmp_path):
    lis = Listener()
    sp = start_sim("--signing-key", "perimeter-test", "--speedup", "3", "--out", f"127.0.0.1:{lis.port}")
    mp = MavProxy(f"udpout:127.0.0.1:{sp.port}", tmp_path)
    try:
        mp.wait_for("online system 1", 30)
        mp.wait_for("GPS lock", 15)
        mp.send("mode guided")  # unsigned: dropped by the vehicle, which says so
        mp.wait_for("Signing required", 15)
        assert "DO_SET_MODE: ACCEPTED" not in mp.read()
        mp.send("signing key perimeter-test")  # MAVProxy now signs with SHA-256(passphrase)
        time.sleep(0.5)
        mp.send("mode guided")
        mp.wait_for("DO_SET_MODE: ACCEPTED", 10)
        mp.send("arm throttle")
        mp.wait_for("COMPONENT_ARM_DISARM: ACCEPTED", 10)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            lis.pump()
            hb = lis.latest.get("HEARTBEAT")
            if hb is not None and hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 4:
                break
        else:
            raise AssertionError("vehicle did not report GUIDED + armed")
    finally:
        mp.stop()
        lis.sock.close()
