"""The telemetry of one vehicle: a builder per message, each from the autopilot's state at the current tick.

:class:`Telemetry` builds every message the vehicle streams or sends on request (HEARTBEAT, SYS_STATUS,
ATTITUDE, LOCAL_POSITION_NED, ...) as pymavlink message objects stamped with sim time; ``builders`` is the
table by message id that the per-tick emit and REQUEST_MESSAGE look up. The geodetic position is computed
once per state (several messages of one tick need it). No sockets, no schedule (``streams.py`` says what
is due).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.core import Autopilot
from sim.autopilot.messages import (
    TYPE_MASK_ACC,
    TYPE_MASK_POS,
    TYPE_MASK_VEL,
    TYPE_MASK_YAW,
    TYPE_MASK_YAW_RATE,
    MsgId,
)
from sim.rotation import euler_of_quat_wxyz, rot_of_quat_wxyz
from sim.vehicle import VehicleState

_SENSORS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_GPS
    | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mav.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mav.MAV_SYS_STATUS_AHRS
    | mav.MAV_SYS_STATUS_SENSOR_BATTERY
    | mav.MAV_SYS_STATUS_PREARM_CHECK
)
#: messages that exist only once the estimator has set home / the EKF origin
NEEDS_ORIGIN = (mav.MAVLINK_MSG_ID_HOME_POSITION, mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
_NEEDS_EKF = (
    mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_AHRS | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
)


class Telemetry:
    """The message builders of one vehicle (``builders``: message id -> builder)."""

    def __init__(self, autopilot: Autopilot, origin: GeoOrigin, *, instance: int = 0) -> None:
        self.autopilot = autopilot
        self.origin = origin
        self.instance = instance
        self.mav_type = mav.MAV_TYPE_QUADROTOR if autopilot.kind == "quad" else mav.MAV_TYPE_GROUND_ROVER
        #: build from this state instead of the model's (``TelemetryEncoder.encode_all``, benchmarks)
        self.state_override: VehicleState | None = None
        #: set by the I/O layer: dropped input (SYS_STATUS errors_comm), bad signatures (errors_count1)
        self.rx_dropped = 0
        self.rx_bad_signature = 0
        self.builders: dict[MsgId, Callable[[], mav.MAVLink_message | None]] = self._builders()
        self._geo_of: VehicleState | None = None  # the state whose geodetic position is in _geo
        self._geo: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def _st(self) -> VehicleState:
        return self.autopilot.state if self.state_override is None else self.state_override

    def _time_boot_ms(self) -> int:
        return round(self.autopilot.t_s * 1000.0) & 0xFFFFFFFF

    def _time_usec(self) -> int:
        return round(self.autopilot.t_s * 1e6)

    def build(self, msg_id: MsgId) -> mav.MAVLink_message | None:
        """Build the message ``msg_id`` from the current state, or None if not supported."""
        fn = self.builders.get(msg_id)
        return None if fn is None else fn()

    def _builders(self) -> dict[MsgId, Callable[[], mav.MAVLink_message | None]]:
        return {
            mav.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            mav.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            mav.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            mav.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            mav.MAVLINK_MSG_ID_ODOMETRY: self.odometry,
            mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self.position_target_local_ned,
            mav.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            mav.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            mav.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: self.gps_global_origin,
            mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            mav.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT: self.ekf_status_report,
            mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS: self.estimator_status,
            mav.MAVLINK_MSG_ID_FENCE_STATUS: self.fence_status,
        }

    def heartbeat(self) -> mav.MAVLink_message:
        """HEARTBEAT as the flavour encodes it."""
        ap = self.autopilot
        return mav.MAVLink_heartbeat_message(
            self.mav_type,
            ap.flavour.mav_autopilot,
            ap.base_mode(),
            ap.mode.custom_mode,
            ap.system_status(),
            3,
        )

    def sys_status(self) -> mav.MAVLink_message:
        """SYS_STATUS with sensor bits and the battery.

        The geofence bit is ArduPilot's only (PX4 has none): present, enabled when a fence is enforced,
        healthy unless breached. GPS, AHRS, xy position and the pre-arm check are unhealthy until the
        estimator is ready or without a GPS fix; the pre-arm check also when a pre-arm check fails.
        errors_comm counts dropped input datagrams/frames, errors_count1 the badly signed ones.
        """
        ap = self.autopilot
        present = enabled = health = _SENSORS
        if ap.flavour.reports_fence_status:
            present |= mav.MAV_SYS_STATUS_GEOFENCE
            health |= mav.MAV_SYS_STATUS_GEOFENCE
            cfg = ap.failsafe_params().fence
            if ap.geofence.active(cfg) or cfg.items:
                enabled |= mav.MAV_SYS_STATUS_GEOFENCE
            if ap.fence_breached:
                health &= ~mav.MAV_SYS_STATUS_GEOFENCE
        if not ap.ready or not ap.gps_fix():
            health &= ~(_NEEDS_EKF | mav.MAV_SYS_STATUS_PREARM_CHECK)
        elif not ap.armed and (not ap.mode.can_arm or ap.prearm_reason() is not None):
            health &= ~mav.MAV_SYS_STATUS_PREARM_CHECK
        volts, amps, remaining = self._battery()
        return mav.MAVLink_sys_status_message(
            present,
            enabled,
            health,
            250,
            round(volts * 1000),
            round(amps * 100),
            remaining,
            0,
            min(self.rx_dropped, 65535),
            min(self.rx_bad_signature, 65535),
            0,
            0,
            0,
        )

    def _battery(self) -> tuple[float, float, int]:
        """(V, A, %): the model's battery; the flavour's knobs (``Autopilot.battery_override``) on top."""
        st = self._st()
        ap = self.autopilot
        volts = float(st.extra.get("battery_v", 16.2 if ap.kind == "quad" else 12.4))
        amps = float(st.extra.get("battery_a", (18.0 if ap.kind == "quad" else 3.0) if st.armed else 0.5))
        cells = 4 if ap.kind == "quad" else 3
        per_cell = volts / cells  # LiPo: 4.2 V full, 3.5 V empty under load (linear estimate)
        remaining = int(
            st.extra.get("battery_remaining_pct", min(100.0, max(0.0, (per_cell - 3.5) / 0.7 * 100)))
        )
        v_override, pct_override = ap.battery_override(cells)
        return (
            (volts if v_override is None else v_override),
            amps,
            (remaining if pct_override is None else pct_override),
        )

    def extended_sys_state(self) -> mav.MAVLink_message:
        """EXTENDED_SYS_STATE with the landed state."""
        return mav.MAVLink_extended_sys_state_message(
            mav.MAV_VTOL_STATE_UNDEFINED, self.autopilot.landed_state()
        )

    def attitude(self) -> mav.MAVLink_message:
        """ATTITUDE (roll, pitch, yaw and body rates)."""
        st = self._st()
        r, p, y = euler_of_quat_wxyz(st.quat_wxyz)
        w = st.omega_frd_radps
        return mav.MAVLink_attitude_message(self._time_boot_ms(), r, p, y, w[0], w[1], w[2])

    def attitude_quaternion(self) -> mav.MAVLink_message:
        """ATTITUDE_QUATERNION (scalar first, body FRD -> NED)."""
        st = self._st()
        q = st.quat_wxyz
        w = st.omega_frd_radps
        return mav.MAVLink_attitude_quaternion_message(
            self._time_boot_ms(), q[0], q[1], q[2], q[3], w[0], w[1], w[2], [0.0, 0.0, 0.0, 0.0]
        )

    def local_position_ned(self) -> mav.MAVLink_message:
        """LOCAL_POSITION_NED about home."""
        st = self._st()
        p, v = st.pos_ned_m, st.vel_ned_mps
        return mav.MAVLink_local_position_ned_message(
            self._time_boot_ms(), p[0], p[1], p[2], v[0], v[1], v[2]
        )

    def _geodetic(self) -> tuple[float, float, float]:
        """The state's (lat, lon, alt), computed once per state.

        GLOBAL_POSITION_INT, GPS_RAW_INT and VFR_HUD often fall due on one tick, and the ECEF -> geodetic
        iteration is the dearest part of each.
        """
        st = self._st()
        if st is not self._geo_of:
            self._geo_of, self._geo = st, self.origin.from_ned(st.pos_ned_m)
        return self._geo

    def _heading_cdeg(self) -> int:
        _, _, yaw = euler_of_quat_wxyz(self._st().quat_wxyz)
        return round(math.degrees(yaw) % 360.0 * 100.0) % 36000

    def global_position_int(self) -> mav.MAVLink_message:
        """GLOBAL_POSITION_INT from home's geodetic origin."""
        st = self._st()
        lat, lon, alt = self._geodetic()
        v = st.vel_ned_mps
        return mav.MAVLink_global_position_int_message(
            self._time_boot_ms(),
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000),
            round(-st.pos_ned_m[2] * 1000),
            round(v[0] * 100),
            round(v[1] * 100),
            round(v[2] * 100),
            self._heading_cdeg(),
        )

    def gps_raw_int(self) -> mav.MAVLink_message:
        """GPS_RAW_INT: a 3D fix once the estimator is ready."""
        st = self._st()
        lat, lon, alt = self._geodetic()
        v = st.vel_ned_mps
        gs = math.hypot(v[0], v[1])
        cog = round(math.degrees(math.atan2(v[1], v[0])) % 360.0 * 100) % 36000 if gs > 0.2 else 0
        ap = self.autopilot
        sats, hdop = ap.gps_quality()
        fix = mav.GPS_FIX_TYPE_3D_FIX if ap.ready and ap.gps_fix() else mav.GPS_FIX_TYPE_NO_FIX
        if not ap.gps_fix():
            hdop = 100.0
        return mav.MAVLink_gps_raw_int_message(
            self._time_usec(),
            fix,
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000),
            min(round(hdop * 100), 65534),
            min(round(hdop * 157), 65534),  # VDOP: as 110 is to 70
            round(gs * 100),
            cog,
            sats,
            round(alt * 1000),
            300,
            500,
            100,
            0,
            0,
        )

    def odometry(self) -> mav.MAVLink_message:
        """ODOMETRY: pose in LOCAL_NED, velocity and rates in BODY_FRD."""
        st = self._st()
        q = st.quat_wxyz
        v_body = rot_of_quat_wxyz(q).T @ st.vel_ned_mps
        w = st.omega_frd_radps
        nan21 = [math.nan] + [0.0] * 20
        return mav.MAVLink_odometry_message(
            self._time_usec(),
            mav.MAV_FRAME_LOCAL_NED,
            mav.MAV_FRAME_BODY_FRD,
            st.pos_ned_m[0],
            st.pos_ned_m[1],
            st.pos_ned_m[2],
            [q[0], q[1], q[2], q[3]],
            v_body[0],
            v_body[1],
            v_body[2],
            w[0],
            w[1],
            w[2],
            nan21,
            nan21,
            0,
            mav.MAV_ESTIMATOR_TYPE_AUTOPILOT,
            100,
        )

    def position_target_local_ned(self) -> mav.MAVLink_message:
        """POSITION_TARGET_LOCAL_NED: the reference the position controller tracks."""
        ref = self.autopilot.position_target()
        tm = 0
        pos, vel, acc = ref.pos_ned_m, ref.vel_ned_mps, ref.acc_ned_mps2
        if pos is None:
            tm |= TYPE_MASK_POS
            pos = np.zeros(3)
        if vel is None:
            tm |= TYPE_MASK_VEL
            vel = np.zeros(3)
        if acc is None:
            tm |= TYPE_MASK_ACC
            acc = np.zeros(3)
        yaw = ref.yaw_rad
        if yaw is None:
            tm |= TYPE_MASK_YAW
            yaw = 0.0
        yaw_rate = ref.yaw_rate_radps
        if yaw_rate is None:
            tm |= TYPE_MASK_YAW_RATE
            yaw_rate = 0.0
        return mav.MAVLink_position_target_local_ned_message(
            self._time_boot_ms(),
            mav.MAV_FRAME_LOCAL_NED,
            tm,
            pos[0],
            pos[1],
            pos[2],
            vel[0],
            vel[1],
            vel[2],
            acc[0],
            acc[1],
            acc[2],
            yaw,
            yaw_rate,
        )

    def battery_status(self) -> mav.MAVLink_message:
        """BATTERY_STATUS (a 4S LiPo for the quad, 3S for the rover)."""
        volts, amps, remaining = self._battery()
        cells = 4 if self.autopilot.kind == "quad" else 3
        mv = round(volts * 1000 / cells)
        voltages = [mv] * cells + [65535] * (10 - cells)
        return mav.MAVLink_battery_status_message(
            0,
            mav.MAV_BATTERY_FUNCTION_ALL,
            mav.MAV_BATTERY_TYPE_LIPO,
            32767,
            voltages,
            round(amps * 100),
            -1,
            -1,
            remaining,
            0,
            mav.MAV_BATTERY_CHARGE_STATE_OK,
            [0, 0, 0, 0],
            0,
            0,
        )

    def vfr_hud(self) -> mav.MAVLink_message:
        """VFR_HUD (ground speed, heading, AMSL altitude, climb rate)."""
        st = self._st()
        v = st.vel_ned_mps
        gs = math.hypot(v[0], v[1])
        _, _, alt = self._geodetic()
        throttle = 50 if (st.armed and not self.autopilot.landed) else 0
        return mav.MAVLink_vfr_hud_message(gs, gs, self._heading_cdeg() // 100, throttle, alt, -v[2])

    def home_position(self) -> mav.MAVLink_message:
        """HOME_POSITION: home is the local NED origin."""
        o = self.origin
        return mav.MAVLink_home_position_message(
            round(o.lat_deg * 1e7),
            round(o.lon_deg * 1e7),
            round(o.alt_m * 1000),
            0.0,
            0.0,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            self._time_usec(),
        )

    def gps_global_origin(self) -> mav.MAVLink_message:
        """GPS_GLOBAL_ORIGIN (EKF origin = home)."""
        o = self.origin
        return mav.MAVLink_gps_global_origin_message(
            round(o.lat_deg * 1e7), round(o.lon_deg * 1e7), round(o.alt_m * 1000), self._time_usec()
        )

    def ekf_status_report(self) -> mav.MAVLink_message | None:
        """EKF_STATUS_REPORT (ArduPilot only): attitude only until the estimator is ready, then everything."""
        if not self.autopilot.flavour.reports_ekf_status:
            return None
        return mav.MAVLink_ekf_status_report_message(self._ekf_flags(), 0.02, 0.02, 0.02, 0.01, 0.0, 0.0)

    def _ekf_flags(self) -> int:
        """The estimator's flags (EKF_STATUS_REPORT, ESTIMATOR_STATUS).

        Attitude only (constant-position mode) until the estimator is ready; without GPS no horizontal
        position (ArduPilot's 0x27 with SIM_GPS1_ENABLE 0); else everything.
        """
        flags: int = mav.EKF_ATTITUDE
        if not self.autopilot.ready:
            return int(flags | mav.EKF_CONST_POS_MODE)
        flags |= mav.EKF_VELOCITY_HORIZ | mav.EKF_VELOCITY_VERT | mav.EKF_POS_VERT_ABS
        if self.autopilot.gps_fix():
            flags |= (
                mav.EKF_POS_HORIZ_REL
                | mav.EKF_POS_HORIZ_ABS
                | mav.EKF_PRED_POS_HORIZ_REL
                | mav.EKF_PRED_POS_HORIZ_ABS
            )
        return flags

    def estimator_status(self) -> mav.MAVLink_message | None:
        """ESTIMATOR_STATUS (PX4 only; ArduPilot has EKF_STATUS_REPORT): the same flags, and the accuracy."""
        if self.autopilot.flavour.reports_ekf_status:
            return None
        ekf = self._ekf_flags()
        return mav.MAVLink_estimator_status_message(
            self._time_usec(), ekf, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0, 0.3, 0.5
        )

    def fence_status(self) -> mav.MAVLink_message | None:
        """FENCE_STATUS (ArduPilot only, while a fence is enforced): breached, how often, what, the mitigation."""
        ap = self.autopilot
        cfg = ap.failsafe_params().fence
        if not ap.flavour.reports_fence_status or not ap.geofence.active(cfg):
            return None
        g = ap.geofence
        mitigation = mav.FENCE_MITIGATE_VEL_LIMIT if g.mitigating else mav.FENCE_MITIGATE_NONE
        return mav.MAVLink_fence_status_message(
            int(ap.fence_breached), min(g.breach_count, 65535), g.breach_type, g.breach_time_ms, mitigation
        )

    def system_time(self) -> mav.MAVLink_message:
        """SYSTEM_TIME (unix time 0: the sim has no wall clock; boot time from sim time)."""
        return mav.MAVLink_system_time_message(0, self._time_boot_ms())

    def autopilot_version(self) -> mav.MAVLink_message:
        """AUTOPILOT_VERSION with the capability bits clients look for."""
        fl = self.autopilot.flavour
        caps = (
            mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
            | mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        )
        caps |= (
            mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            if fl.int_params_bytewise
            else mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        )
        major, minor, patch = fl.firmware_version
        version = (major << 24) | (minor << 16) | (patch << 8) | mav.FIRMWARE_VERSION_TYPE_OFFICIAL
        uid = (0x5E1 << 32) | (self.instance << 16) | (self.autopilot.sysid << 8) | fl.uid_flavour_bit
        return mav.MAVLink_autopilot_version_message(
            caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18
        )
