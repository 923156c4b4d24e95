"""MAVLink semantics of the simulated autopilots, driven in lockstep over real UDP (fast, deterministic)."""

from __future__ import annotations

import math
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from perimeter_mav.geo import GeoOrigin

pytestmark = pytest.mark.loopback

POS_ONLY = 0b110111111000
VEL_ONLY = 0b110111000111
AP_GUIDED, AP_LOITER, AP_LAND, AP_RTL = 4, 5, 9, 6
PX4_OFFBOARD = 6 << 16
PX4_HOLD = (4 << 16) | (3 << 24)


def last(msgs, kind):
    got = [m for m in msgs if m.get_type() == kind]
    assert got, f"no {kind} in {len(msgs)} messages"
    return got[-1]


def texts(msgs):
    return [m.text for m in msgs if m.get_type() == "STATUSTEXT"]


def target_local(x, y, z, mask=POS_ONLY, frame=mav.MAV_FRAME_LOCAL_NED, vel=(0, 0, 0), yaw=0.0):
    return mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, x, y, z, vel[0], vel[1], vel[2], 0, 0, 0, yaw, 0
    )


def ap_takeoff(link, alt=5.0):
    link.advance(1.5)
    assert link.command(mav.MAV_CMD_DO_SET_MODE, 1, AP_GUIDED)[0].result == 0
    assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == 0
    assert link.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt)[0].result == 0
    msgs = link.advance(alt / 2.5 + 3.0)
    assert abs(last(msgs, "LOCAL_POSITION_NED").z + alt) < 0.2
    return msgs


@pytest.fixture
def ardupilot(start_sim, lockstep_link):
    sp = start_sim("--lockstep", "--autopilot", "ardupilot")
    return lockstep_link(sp.port)


@pytest.fixture
def px4(start_sim, lockstep_link):
    sp = start_sim("--lockstep", "--autopilot", "px4")
    return lockstep_link(sp.port, gcs_heartbeat=True)  # PX4 says its STATUSTEXTs to ground stations only


def test_heartbeat_params_mission_timesync_version(ardupilot):
    link = ardupilot
    msgs = link.advance(1.0)
    hb = last(msgs, "HEARTBEAT")
    assert (hb.type, hb.autopilot, hb.custom_mode) == (
        mav.MAV_TYPE_QUADROTOR,
        mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
        0,
    )
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & 128
    status = last(msgs, "SYS_STATUS")
    bits = mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_GEOFENCE
    assert status.onboard_control_sensors_health & bits == bits
    # parameters
    link.send(mav.MAVLink_param_request_list_message(1, 1))
    params = link.recv_all(lambda m: m.get_type() == "PARAM_VALUE" and m.param_index == m.param_count - 1)
    names = {m.param_id for m in params if m.get_type() == "PARAM_VALUE"}
    assert {"WPNAV_SPEED", "GUID_TIMEOUT", "FENCE_RADIUS", "SYSID_THISMAV", "FS_GCS_ENABLE"} <= names
    link.send(mav.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 500.0, mav.MAV_PARAM_TYPE_REAL32))
    echo = last(link.recv_all(lambda m: m.get_type() == "PARAM_VALUE"), "PARAM_VALUE")
    assert echo.param_id == "WPNAV_SPEED" and echo.param_value == 500.0
    link.send(mav.MAVLink_param_request_read_message(1, 1, b"WPNAV_SPEED", -1))
    assert last(link.recv_all(lambda m: m.get_type() == "PARAM_VALUE"), "PARAM_VALUE").param_value == 500.0
    # missions (plan, fence, rally) are empty
    for mtype in (0, 1, 2):
        link.send(mav.MAVLink_mission_request_list_message(1, 1, mtype))
        count = last(link.recv_all(lambda m: m.get_type() == "MISSION_COUNT"), "MISSION_COUNT")
        assert count.count == 0 and count.mission_type == mtype
    # timesync
    link.send(mav.MAVLink_timesync_message(0, 123456))
    ts = last(link.recv_all(lambda m: m.get_type() == "TIMESYNC"), "TIMESYNC")
    assert ts.ts1 == 123456 and ts.tc1 == 1_000_000_000
    # AUTOPILOT_VERSION, HOME_POSITION, GPS_GLOBAL_ORIGIN on request
    ack, got = link.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    ver = last(got + link.recv_all(lambda m: m.get_type() == "AUTOPILOT_VERSION", 2.0), "AUTOPILOT_VERSION")
    need = (
        mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    )
    assert ack.result == 0 and ver.capabilities & need == need
    link.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION)
    home = last(link.recv_all(lambda m: m.get_type() == "HOME_POSITION"), "HOME_POSITION")
    assert (home.latitude, home.longitude, home.altitude) == (-353632610, 1491652300, 584000)
    # every command gets an ack; what is not implemented is UNSUPPORTED
    assert link.command(mav.MAV_CMD_DO_SET_SERVO, 1, 1500)[0].result == mav.MAV_RESULT_UNSUPPORTED
    # SET_MESSAGE_INTERVAL changes a stream's rate (sim time)
    assert (
        link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000)[0].result
        == 0
    )
    msgs = link.advance(1.0)
    assert 50 <= len([m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]) <= 51


def test_px4_param_encoding_and_modes(px4):
    link = px4
    msgs = link.advance(1.2)
    hb = last(msgs, "HEARTBEAT")
    assert hb.autopilot == mav.MAV_AUTOPILOT_PX4 and hb.custom_mode == PX4_HOLD
    link.send(mav.MAVLink_param_request_read_message(1, 1, b"COM_OBL_RC_ACT", -1))
    pv = last(link.recv_all(lambda m: m.get_type() == "PARAM_VALUE"), "PARAM_VALUE")
    assert pv.param_type == mav.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 0  # bytewise INT32
    four = struct.unpack("<f", struct.pack("<i", 4))[0]
    link.send(mav.MAVLink_param_set_message(1, 1, b"COM_OBL_RC_ACT", four, mav.MAV_PARAM_TYPE_INT32))
    pv = last(link.recv_all(lambda m: m.get_type() == "PARAM_VALUE"), "PARAM_VALUE")
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 4
    # OFFBOARD refused without a setpoint stream
    ack, msgs = link.command(mav.MAV_CMD_DO_SET_MODE, 1, 6)
    assert ack.result == mav.MAV_RESULT_DENIED and any("offboard" in t.lower() for t in texts(msgs))
    for _ in range(5):
        link.send(target_local(0, 0, -4))
        link.advance(0.1)
    assert link.command(mav.MAV_CMD_DO_SET_MODE, 1, 6)[0].result == 0
    assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == 0
    msgs = []
    for _ in range(60):  # offboard takes off on the position setpoint
        link.send(target_local(3, 2, -4))
        msgs += link.advance(0.1)
    lp = last(msgs, "LOCAL_POSITION_NED")
    assert abs(lp.x - 3) < 0.3 and abs(lp.z + 4) < 0.3
    assert last(msgs, "HEARTBEAT").custom_mode == PX4_OFFBOARD
    # setpoint loss -> COM_OBL_RC_ACT = 4 -> LAND after COM_OF_LOSS_T (1 s)
    msgs = link.advance(2.0)
    assert any("offboard signal lost" in t for t in texts(msgs))
    assert last(msgs, "HEARTBEAT").custom_mode == (4 << 16) | (6 << 24)
    msgs = link.advance(8.0)
    assert last(msgs, "EXTENDED_SYS_STATE").landed_state == mav.MAV_LANDED_STATE_ON_GROUND
    assert not last(msgs, "HEARTBEAT").base_mode & 128  # auto-disarmed after landing


def test_px4_takeoff_command_uses_mis_takeoff_alt(px4):
    link = px4
    link.advance(1.2)
    link.send(mav.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 4.0, mav.MAV_PARAM_TYPE_REAL32))
    link.recv_all(lambda m: m.get_type() == "PARAM_VALUE")
    assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == 0
    assert (
        link.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)[0].result == 0
    )
    msgs = link.advance(1.0)
    assert last(msgs, "HEARTBEAT").custom_mode == (4 << 16) | (2 << 24)  # AUTO.TAKEOFF
    assert last(msgs, "EXTENDED_SYS_STATE").landed_state == mav.MAV_LANDED_STATE_TAKEOFF
    msgs = link.advance(5.0)
    assert abs(last(msgs, "LOCAL_POSITION_NED").z + 4.0) < 0.2
    odo, lp = last(msgs, "ODOMETRY"), last(msgs, "LOCAL_POSITION_NED")
    assert odo.frame_id == mav.MAV_FRAME_LOCAL_NED and odo.child_frame_id == mav.MAV_FRAME_BODY_FRD
    assert abs(odo.z - lp.z) < 0.1 and abs(odo.z + 4.0) < 0.2
    assert last(msgs, "HEARTBEAT").custom_mode == PX4_HOLD  # TAKEOFF -> HOLD when done
    assert link.command(mav.MAV_CMD_NAV_LAND)[0].result == 0
    msgs = link.advance(12.0)
    assert last(msgs, "EXTENDED_SYS_STATE").landed_state == mav.MAV_LANDED_STATE_ON_GROUND


def test_ardupilot_prearm_and_takeoff_rules(ardupilot):
    link = ardupilot
    ack, msgs = link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)  # t = 0: estimator not ready
    assert ack.result == mav.MAV_RESULT_FAILED and any(t.startswith("PreArm") for t in texts(msgs))
    link.advance(1.5)
    assert link.command(mav.MAV_CMD_DO_SET_MODE, 1, AP_LAND)[0].result == 0
    ack, msgs = link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == mav.MAV_RESULT_FAILED and any("not armable" in t for t in texts(msgs))
    assert link.command(mav.MAV_CMD_DO_SET_MODE, 1, AP_LOITER)[0].result == 0
    assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == 0
    ack, _ = link.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)  # not in GUIDED
    assert ack.result == mav.MAV_RESULT_FAILED
    link.send(target_local(5, 0, -5))  # ignored outside GUIDED
    msgs = link.advance(2.0)
    assert abs(last(msgs, "LOCAL_POSITION_NED").z) < 0.05
    assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)[0].result == 0
    assert link.command(mav.MAV_CMD_DO_SET_MODE, 1, 99)[0].result == mav.MAV_RESULT_UNSUPPORTED


def test_ardupilot_setpoint_frames_and_guided_timeout(ardupilot):
    link = ardupilot
    ap_takeoff(link, 5.0)
    # BODY_OFFSET_NED: 4 m "forward" with the home heading (353 deg) -> mostly north, a little west
    link.send(target_local(4, 0, 0, frame=mav.MAV_FRAME_BODY_OFFSET_NED))
    msgs = link.advance(6.0)
    lp = last(msgs, "LOCAL_POSITION_NED")
    yaw = math.radians(353.0)
    assert abs(lp.x - 4 * math.cos(yaw)) < 0.3 and abs(lp.y - 4 * math.sin(yaw)) < 0.3 and abs(lp.z + 5) < 0.3
    # velocity target: flies, then stops after GUID_TIMEOUT (3 s) and holds
    link.send(target_local(0, 0, 0, mask=VEL_ONLY, vel=(1.0, 0.0, 0.0)))
    msgs = link.advance(2.0)
    assert last(msgs, "LOCAL_POSITION_NED").vx > 0.8
    msgs = link.advance(4.0)
    lp1 = last(msgs, "LOCAL_POSITION_NED")
    msgs = link.advance(2.0)
    lp2 = last(msgs, "LOCAL_POSITION_NED")
    assert abs(lp2.vx) < 0.05 and abs(lp2.x - lp1.x) < 0.1
    # SET_POSITION_TARGET_GLOBAL_INT, relative altitude: 20 m east of home at 8 m
    o = GeoOrigin(-35.363261, 149.165230, 584.0)
    lat, lon, _ = o.from_ned([0.0, 20.0, 0.0])
    link.send(
        mav.MAVLink_set_position_target_global_int_message(
            0, 1, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POS_ONLY, round(lat * 1e7), round(lon * 1e7), 8.0,
            0, 0, 0, 0, 0, 0, 0, 0,
        )
    )  # fmt: skip
    msgs = link.advance(10.0)
    lp = last(msgs, "LOCAL_POSITION_NED")
    assert abs(lp.x) < 0.3 and abs(lp.y - 20) < 0.3 and abs(lp.z + 8) < 0.3
    gp = last(msgs, "GLOBAL_POSITION_INT")
    assert abs(gp.relative_alt - 8000) < 300 and abs(gp.alt - 592000) < 300
    pt = last(msgs, "POSITION_TARGET_LOCAL_NED")
    assert abs(pt.y - 20) < 0.05
    # LAND: descends, disarms
    assert link.command(mav.MAV_CMD_NAV_LAND)[0].result == 0
    msgs = link.advance(25.0)
    assert any("Land complete" in t for t in texts(msgs))
    assert not last(msgs, "HEARTBEAT").base_mode & 128


def _fenced_copter(start_sim, lockstep_link, *params: str):
    args = ["--param", "FENCE_ENABLE=1", "--param", "FENCE_RADIUS=30", "--param", "FENCE_ACTION=2"]
    sp = start_sim("--lockstep", *args, *(a for p in params for a in ("--param", p)))
    link = lockstep_link(sp.port)
    msgs = ap_takeoff(link, 4.0)
    assert last(msgs, "SYS_STATUS").onboard_control_sensors_enabled & mav.MAV_SYS_STATUS_GEOFENCE
    link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_FENCE_STATUS, 200_000)
    # a destination outside the fence is refused by GUIDED; fly by velocity instead
    link.send(target_local(50, 0, -4))
    msgs = link.advance(2.0)
    assert abs(last(msgs, "LOCAL_POSITION_NED").x) < 0.2
    return link


def test_ardupilot_fence_breach_lands(start_sim, lockstep_link):
    link = _fenced_copter(start_sim, lockstep_link, "AVOID_ENABLE=0")  # (no avoidance: it breaches)
    for _ in range(20):
        link.send(target_local(0, 0, 0, mask=VEL_ONLY, vel=(5.0, 0.0, 0.0)))
        msgs = link.advance(0.5)
        if any("ence" in t for t in texts(msgs)):
            break
    assert "Circle fence breached" in texts(msgs)  # ArduCopter's words (AC_Fence print_fence_message)
    fs = last(msgs, "FENCE_STATUS")
    assert fs.breach_status == 1 and fs.breach_type == mav.FENCE_BREACH_BOUNDARY and fs.breach_count == 1
    assert not last(msgs, "SYS_STATUS").onboard_control_sensors_health & mav.MAV_SYS_STATUS_GEOFENCE
    msgs = link.advance(1.0)
    assert last(msgs, "HEARTBEAT").custom_mode == AP_LAND


def test_ardupilot_avoidance_stops_a_velocity_push_at_the_margin(start_sim, lockstep_link):
    link = _fenced_copter(start_sim, lockstep_link)  # AVOID_ENABLE 3, FENCE_MARGIN 2: as ArduCopter
    for _ in range(40):
        link.send(target_local(0, 0, 0, mask=VEL_ONLY, vel=(3.0, 0.0, 0.0)))
        msgs = link.advance(0.5)
    x = last(msgs, "LOCAL_POSITION_NED").x
    assert 27.5 < x < 28.5, x  # stopped FENCE_MARGIN inside the 30 m circle (SITL: 43.0-43.2 of 45)
    fs = last(msgs, "FENCE_STATUS")
    assert fs.breach_status == 0 and fs.breach_mitigation == mav.FENCE_MITIGATE_VEL_LIMIT
    assert not any("breached" in t for t in texts(msgs))


def test_two_homes_report_consistent_global_positions(start_sim, lockstep_link):
    a = GeoOrigin(47.397742, 8.545594, 488.0)
    lat_b, lon_b, alt_b = a.from_ned([120.0, -35.0, 0.0])
    sp_a = start_sim("--lockstep", "--home", "47.397742,8.545594,488,0", "--autopilot", "px4")
    sp_b = start_sim("--lockstep", "--home", f"{lat_b:.9f},{lon_b:.9f},{alt_b:.4f},90", "--vehicle", "rover")
    ga = last(lockstep_link(sp_a.port).advance(1.0), "GLOBAL_POSITION_INT")
    msgs_b = lockstep_link(sp_b.port).advance(1.0)
    gb = last(msgs_b, "GLOBAL_POSITION_INT")
    assert abs(gb.hdg - 9000) <= 1
    ned_b = a.to_ned(gb.lat * 1e-7, gb.lon * 1e-7, gb.alt * 1e-3)
    assert abs(ned_b[0] - 120.0) < 0.02 and abs(ned_b[1] + 35.0) < 0.02 and abs(ned_b[2]) < 0.01
    assert a.to_ned(ga.lat * 1e-7, ga.lon * 1e-7, ga.alt * 1e-3) == pytest.approx([0, 0, 0], abs=0.02)
    assert last(msgs_b, "HEARTBEAT").type == mav.MAV_TYPE_GROUND_ROVER


def test_rover_guided_drives_to_target(start_sim, lockstep_link):
    sp = start_sim("--lockstep", "--vehicle", "rover", "--param", "CRUISE_SPEED=3")
    link = lockstep_link(sp.port)
    link.advance(1.5)
    assert link.command(mav.MAV_CMD_DO_SET_MODE, 1, 15)[0].result == 0
    assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == 0
    assert link.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)[0].result == mav.MAV_RESULT_UNSUPPORTED
    link.send(target_local(15, 10, 0))
    msgs = link.advance(15.0)
    lp = last(msgs, "LOCAL_POSITION_NED")
    assert math.hypot(lp.x - 15, lp.y - 10) < 1.0 and lp.z == 0.0
    assert max(math.hypot(m.vx, m.vy) for m in msgs if m.get_type() == "LOCAL_POSITION_NED") < 3.1


def test_ardupilot_gcs_failsafe_rtl(start_sim, lockstep_link):
    sp = start_sim("--lockstep", "--param", "FS_GCS_ENABLE=1", "--param", "RTL_ALT=800")
    link = lockstep_link(sp.port)
    ap_takeoff(link, 4.0)  # no GCS heartbeat yet: the failsafe only watches a GCS it has heard
    link.send(target_local(6, 0, -4))
    msgs = []
    for _ in range(4):  # the GCS keeps beating for 4 s, then goes silent
        link.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
        msgs += link.advance(1.0)
    assert not any("GCS Failsafe" in t for t in texts(msgs))
    msgs = link.advance(6.0)
    assert any("GCS Failsafe" in t for t in texts(msgs))
    assert last(msgs, "HEARTBEAT").custom_mode == AP_RTL
    msgs = link.advance(30.0)  # climbs to 8 m, returns home, lands, disarms
    lp = last(msgs, "LOCAL_POSITION_NED")
    assert math.hypot(lp.x, lp.y) < 0.6 and abs(lp.z) < 0.1
    assert min(m.z for m in msgs if m.get_type() == "LOCAL_POSITION_NED") < -7.5
    assert not last(msgs, "HEARTBEAT").base_mode & 128


def test_request_data_stream_sets_group_rates(ardupilot):
    link = ardupilot
    link.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_POSITION, 25, 1))
    link.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_EXTRA1, 0, 0))
    msgs = link.advance(2.0)
    count = {
        k: len([m for m in msgs if m.get_type() == k])
        for k in ("GLOBAL_POSITION_INT", "ATTITUDE", "HEARTBEAT")
    }
    assert 49 <= count["GLOBAL_POSITION_INT"] <= 51 and count["ATTITUDE"] == 0 and count["HEARTBEAT"] == 2
    ack, got = link.command(mav.MAV_CMD_GET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    assert ack.result == 0
    mi = last(got + link.recv_all(lambda m: m.get_type() == "MESSAGE_INTERVAL", 2.0), "MESSAGE_INTERVAL")
    assert mi.interval_us == 40000


def test_px4_rover_offboard(start_sim, lockstep_link):
    sp = start_sim("--lockstep", "--vehicle", "rover", "--autopilot", "px4", "--param", "RO_SPEED_LIM=2.5")
    link = lockstep_link(sp.port)
    msgs = link.advance(1.5)
    assert last(msgs, "HEARTBEAT").type == mav.MAV_TYPE_GROUND_ROVER
    link.send(target_local(-10, 8, 0))
    link.advance(0.1)
    assert link.command(mav.MAV_CMD_DO_SET_MODE, 1, 6)[0].result == 0
    assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == 0
    msgs = []
    for _ in range(150):
        link.send(target_local(-10, 8, 0))
        msgs += link.advance(0.1)
    lp = last(msgs, "LOCAL_POSITION_NED")
    assert math.hypot(lp.x + 10, lp.y - 8) < 1.0
    assert max(math.hypot(m.vx, m.vy) for m in msgs if m.get_type() == "LOCAL_POSITION_NED") < 2.6
    assert last(msgs, "HEARTBEAT").custom_mode == PX4_OFFBOARD


def test_default_port_is_derived_from_instance():
    import socket
    import subprocess
    import sys

    from tests.conftest import REPO, stop_process_group

    port = 14560 + 10 * 37
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            pytest.skip(f"port {port} busy")
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim", "--lockstep", "--instance", "37"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        line = proc.stdout.readline()
        assert f"sysid=38 udp=127.0.0.1:{port} " in line
    finally:
        stop_process_group(proc)
        proc.stdout.close()


def test_telemetry_encoder_builds_frames_without_sockets():
    from sim.autopilot._kinematic import KinematicVehicle
    from sim.mavlink_io import TelemetryEncoder, build_stack

    proto = build_stack(KinematicVehicle("quad"), autopilot="px4", home=GeoOrigin(47.0, 8.0, 500.0))
    frames = TelemetryEncoder(proto).encode_all()
    codec = mav.MAVLink(None)
    kinds = [codec.parse_buffer(f)[0].get_type() for f in frames]
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "ODOMETRY", "GLOBAL_POSITION_INT", "SYS_STATUS"} <= set(kinds)
    assert all(f[0] == 0xFD for f in frames)


def test_set_mode_message_command_int_and_streams_content(ardupilot):
    link = ardupilot
    link.advance(1.5)
    link.send(mav.MAVLink_set_mode_message(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, AP_GUIDED))
    ack = last(link.recv_all(lambda m: m.get_type() == "COMMAND_ACK"), "COMMAND_ACK")
    assert ack.command == mav.MAVLINK_MSG_ID_SET_MODE and ack.result == 0  # ArduPilot acks SET_MODE as 11
    link.send(
        mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 1, 0, 0, 0, 0, 0, 0)
    )
    ack = last(link.recv_all(lambda m: m.get_type() == "COMMAND_ACK"), "COMMAND_ACK")
    assert ack.command == mav.MAV_CMD_COMPONENT_ARM_DISARM and ack.result == 0
    link.send(
        mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_DO_SET_ROI_NONE, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    )
    ack = last(link.recv_all(lambda m: m.get_type() == "COMMAND_ACK"), "COMMAND_ACK")
    assert ack.result == mav.MAV_RESULT_UNSUPPORTED
    # commands for another system are not ours: no ack at all
    link.send(
        mav.MAVLink_command_long_message(42, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
    )
    assert not [m for m in link.recv_all(timeout_s=0.3) if m.get_type() == "COMMAND_ACK"]
    assert link.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)[0].result == 0
    msgs = link.advance(5.0)  # 0.5 s motor spool-up, then the climb
    q = last(msgs, "ATTITUDE_QUATERNION")
    assert abs(q.q1**2 + q.q2**2 + q.q3**2 + q.q4**2 - 1.0) < 1e-5
    att = last(msgs, "ATTITUDE")
    assert abs(math.degrees(att.yaw) % 360 - 353.0) < 1.0  # home heading
    assert "ODOMETRY" not in {m.get_type() for m in msgs}  # ArduPilot sends no ODOMETRY ...
    ack = link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ODOMETRY, 100000)
    assert ack[0].result == mav.MAV_RESULT_DENIED  # ... and says so, as its SITL does
    assert "No ap_message for mavlink id (331)" in texts(ack[1] + link.advance(0.1))
    esys = last(msgs, "EXTENDED_SYS_STATE")
    assert esys.landed_state == mav.MAV_LANDED_STATE_IN_AIR
    hb = last(msgs, "HEARTBEAT")
    assert hb.system_status == mav.MAV_STATE_ACTIVE and hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    bat = last(msgs, "BATTERY_STATUS")
    assert 14000 < sum(bat.voltages[:4]) < 17000 and 0 < bat.battery_remaining <= 100
    pt = last(msgs, "POSITION_TARGET_LOCAL_NED")
    assert abs(pt.z + 3.0) < 1e-3 and not pt.type_mask & 0b111


@pytest.mark.parametrize("fdm", ["native", "jsbsim"])
def test_fdm_and_wind_options_fly(start_sim, lockstep_link, fdm):
    if fdm == "jsbsim":
        pytest.importorskip("jsbsim")
    sp = start_sim("--lockstep", "--fdm", fdm, "--wind", "steady=3,0,0;seed=3")
    link = lockstep_link(sp.port)
    ap_takeoff(link, 5.0)
    link.send(target_local(5, 5, -5))
    msgs = link.advance(8.0)
    lp = last(msgs, "LOCAL_POSITION_NED")
    assert math.hypot(lp.x - 5, lp.y - 5) < 0.5 and abs(lp.z + 5) < 0.3
