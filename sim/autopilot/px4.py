"""PX4 flavour: custom_mode = main << 16 | sub << 24, parameters in SI units, OFFBOARD semantics.

Main modes: MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6, STABILIZED 7; AUTO sub-modes READY 1,
TAKEOFF 2, LOITER 3 (HOLD), MISSION 4, RTL 5, LAND 6. OFFBOARD is refused unless setpoints are already
arriving faster than 2 Hz; losing them for COM_OF_LOSS_T triggers COM_OBL_RC_ACT. NAV_TAKEOFF switches to
AUTO.TAKEOFF and climbs to MIS_TAKEOFF_ALT (param7, if finite, is an AMSL altitude as in PX4).
"""

from __future__ import annotations

import math

from perimeter_mav.mavwire import PX4_AUTO_SUB, PX4_MAIN, px4_custom_mode_number
from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.flavour import (
    Behaviour,
    FailsafeAction,
    FenceConfig,
    Flavour,
    ModeSpec,
    param_int,
)
from sim.autopilot.params import ParamSpec, ParamTable

# the numbering (perimeter_mav.mavwire, shared with the link): main modes, AUTO sub-modes
MAIN_MANUAL = PX4_MAIN["MANUAL"]
MAIN_ALTCTL = PX4_MAIN["ALTCTL"]
MAIN_POSCTL = PX4_MAIN["POSCTL"]
MAIN_AUTO = PX4_MAIN["AUTO"]
MAIN_ACRO = PX4_MAIN["ACRO"]
MAIN_OFFBOARD = PX4_MAIN["OFFBOARD"]
MAIN_STABILIZED = PX4_MAIN["STABILIZED"]
SUB_TAKEOFF = PX4_AUTO_SUB["TAKEOFF"]
SUB_LOITER = PX4_AUTO_SUB["LOITER"]
SUB_MISSION = PX4_AUTO_SUB["MISSION"]
SUB_RTL = PX4_AUTO_SUB["RTL"]
SUB_LAND = PX4_AUTO_SUB["LAND"]

_M = mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
_A = mav.MAV_MODE_FLAG_AUTO_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
_O = mav.MAV_MODE_FLAG_GUIDED_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED

PX4_MODES = (
    ModeSpec("MANUAL", px4_custom_mode_number(MAIN_MANUAL), Behaviour.MANUAL, True, _M),
    ModeSpec("ALTCTL", px4_custom_mode_number(MAIN_ALTCTL), Behaviour.MANUAL, True, _M),
    ModeSpec("POSCTL", px4_custom_mode_number(MAIN_POSCTL), Behaviour.MANUAL, True, _M),
    ModeSpec("HOLD", px4_custom_mode_number(MAIN_AUTO, SUB_LOITER), Behaviour.HOLD, True, _A),
    ModeSpec("TAKEOFF", px4_custom_mode_number(MAIN_AUTO, SUB_TAKEOFF), Behaviour.TAKEOFF, True, _A),
    ModeSpec("MISSION", px4_custom_mode_number(MAIN_AUTO, SUB_MISSION), Behaviour.MISSION, True, _A),
    ModeSpec("RTL", px4_custom_mode_number(MAIN_AUTO, SUB_RTL), Behaviour.RTL, False, _A),
    ModeSpec("LAND", px4_custom_mode_number(MAIN_AUTO, SUB_LAND), Behaviour.LAND, False, _A),
    ModeSpec("OFFBOARD", px4_custom_mode_number(MAIN_OFFBOARD), Behaviour.GUIDED, True, _O),
    ModeSpec("STABILIZED", px4_custom_mode_number(MAIN_STABILIZED), Behaviour.MANUAL, True, _M),
    ModeSpec("ACRO", px4_custom_mode_number(MAIN_ACRO), Behaviour.MANUAL, True, _M),
)

_COMMON = (
    ParamSpec("MAV_SYS_ID", 1, True, 1, 250, doc="MAVLink system id"),
    ParamSpec("COM_OF_LOSS_T", 1.0, False, 0, 60, doc="offboard setpoint loss timeout, s"),
    ParamSpec("COM_OBL_RC_ACT", 0, True, 0, 7, doc="offboard loss action: 0-2,5 hold, 3 return, 4 land"),
    ParamSpec("GF_ACTION", 2, True, 0, 5, doc="geofence action: 0 none, 1 warn, 2 hold, 3 return, 5 land"),
    ParamSpec("GF_MAX_HOR_DIST", 0.0, False, 0, 10000, doc="max horizontal distance from home, m (0 off)"),
    ParamSpec("GF_MAX_VER_DIST", 0.0, False, 0, 10000, doc="max altitude above home, m (0 off)"),
    ParamSpec("COM_DISARM_PRFLT", 10.0, False, -1, 20, doc="auto-disarm if not taking off, s (<=0 off)"),
    ParamSpec("COM_DISARM_LAND", 2.0, False, -1, 20, doc="auto-disarm after landing, s (<0 off)"),
    ParamSpec("COM_FAIL_ACT_T", 5.0, False, 0, 25, doc="hold this long before a return / land failsafe, s"),
    ParamSpec("NAV_RCL_ACT", 2, True, 0, 6, doc="RC loss action (no RC here: never triggers)"),
    ParamSpec("NAV_DLL_ACT", 0, True, 0, 6, doc="data link loss action: 0 off (not simulated)"),
    ParamSpec("COM_LOW_BAT_ACT", 0, True, 0, 3, doc="low battery action: 0 warn, 2 land, 3 return then land"),
    ParamSpec("BAT1_V_EMPTY", 3.6, False, 2.5, 4.5, doc="empty cell voltage, V"),
    ParamSpec("BAT_LOW_THR", 0.15, False, 0.12, 0.5, doc="low battery threshold, fraction"),
    ParamSpec("EKF2_REQ_NSATS", 6, True, 4, 12, doc="satellites the estimator needs"),
    ParamSpec("SYS_FAILURE_EN", 1, True, 0, 1, doc="failure injection (MAV_CMD_INJECT_FAILURE) allowed"),
    ParamSpec("SIM_GPS_USED", 14, True, 0, 50, doc="satellites the simulated GPS uses (< 4: no fix)"),
    ParamSpec("SIM_GPS_HDOP", 0.7, False, 0.1, 100, doc="perimeter-sim: the simulated GPS's HDOP"),
)
MC_PARAMS = (
    *_COMMON,
    ParamSpec("BAT1_N_CELLS", 4, True, 1, 16, doc="cells of the battery"),
    ParamSpec("MPC_XY_VEL_MAX", 12.0, False, 0.1, 20, "max_speed_xy_mps", 1.0, "horizontal speed, m/s"),
    ParamSpec("MPC_Z_VEL_MAX_UP", 3.0, False, 0.5, 8, "max_speed_up_mps", 1.0, "climb speed, m/s"),
    ParamSpec("MPC_Z_VEL_MAX_DN", 1.5, False, 0.5, 4, "max_speed_down_mps", 1.0, "descent speed, m/s"),
    ParamSpec("MPC_ACC_HOR", 3.0, False, 2, 15, "max_accel_xy_mps2", 1.0, "horizontal accel, m/s/s"),
    ParamSpec("MPC_ACC_UP_MAX", 4.0, False, 2, 15, "max_accel_z_mps2", 1.0, "vertical accel, m/s/s"),
    ParamSpec(
        "MPC_YAWRAUTO_MAX", 45.0, False, 5, 360, "max_yaw_rate_radps", math.pi / 180, "yaw rate, deg/s"
    ),
    ParamSpec("MIS_TAKEOFF_ALT", 2.5, False, 0, 80, doc="takeoff altitude above home, m"),
    ParamSpec("MPC_LAND_SPEED", 0.7, False, 0.6, 4, doc="landing descent speed, m/s"),
    ParamSpec("RTL_RETURN_ALT", 60.0, False, 0, 150, doc="return altitude above home, m"),
)
ROVER_PARAMS = (
    *_COMMON,
    ParamSpec("BAT1_N_CELLS", 3, True, 1, 16, doc="cells of the battery"),
    ParamSpec("RO_SPEED_LIM", 2.0, False, 0.01, 100, "max_speed_mps", 1.0, "speed limit, m/s"),
    ParamSpec("RO_ACCEL_LIM", 1.0, False, 0.01, 100, "max_accel_mps2", 1.0, "acceleration limit, m/s/s"),
    ParamSpec(
        "RO_YAW_RATE_LIM", 120.0, False, 1, 10000, "max_yaw_rate_radps", math.pi / 180, "yaw rate, deg/s"
    ),
)


def _action(code: int) -> FailsafeAction:
    return {3: FailsafeAction.RTL, 4: FailsafeAction.LAND}.get(code, FailsafeAction.HOLD)


class PX4Flavour(Flavour):
    """PX4 multicopter (``kind="quad"``) or rover (``kind="rover"``)."""

    name = "px4"
    mav_autopilot = mav.MAV_AUTOPILOT_PX4
    arm_denied_result = mav.MAV_RESULT_DENIED
    sysid_param = "MAV_SYS_ID"
    takeoff_switches_mode = True
    setpoint_takes_off = True
    guided_needs_stream = True
    takeoff_alt_is_amsl = True
    mission_refused_when_armed = False
    fence_drops_position_targets = False
    reposition_in_guided = False
    disarm_after_any_landing = True
    fence_enable_param = None
    set_mode_ack_command = mav.MAV_CMD_DO_SET_MODE
    int_params_bytewise = True
    reports_ekf_status = False
    firmware_version = (1, 15, 4)
    uid_flavour_bit = 1
    text_ekf_not_ready = "ekf2 missing data"
    text_armed = "Armed by external command"
    text_disarm_in_air = "Disarming denied: not landed"
    text_landed = "Landing detected"
    text_fence_cleared = ""  # (PX4 says nothing when the vehicle is back inside)
    fence_check_period_s = 0.2  # navigator's geofence check, every 200 ms
    fence_needs_home_inside = True
    mission_current_first = True
    mission_clears_all_types = True
    strict_param_types = True
    failure_injection = True
    statustext_gcs_window_s = 2.5  # only to links that sent a GCS heartbeat lately (mavlink_receiver.cpp)
    statustext_chunks = True

    def _modes(self) -> list[ModeSpec]:
        if self.kind == "rover":
            return [m for m in PX4_MODES if m.name not in ("TAKEOFF", "LAND", "ALTCTL", "STABILIZED")]
        return list(PX4_MODES)

    def param_specs(self) -> list[ParamSpec]:
        """Multicopter or rover parameter table."""
        return list(MC_PARAMS if self.kind == "quad" else ROVER_PARAMS)

    @property
    def initial_mode(self) -> ModeSpec:
        """AUTO.LOITER (HOLD), as PX4 boots without RC."""
        return self.mode_by_name("HOLD")

    def decode_do_set_mode(self, param1: float, param2: float, param3: float) -> int | None:
        """PX4: param1 custom-mode flag, param2 main mode, param3 sub mode."""
        if not param_int(param1) & 1:
            return None
        main = param_int(param2, -1)
        sub = param_int(param3)
        if main == MAIN_AUTO and sub == 0:
            sub = SUB_LOITER
        if main != MAIN_AUTO:
            sub = 0
        return px4_custom_mode_number(main, sub)

    def guided_timeout_s(self, params: ParamTable) -> float:
        """PX4 follows the last setpoint until the offboard-loss failsafe."""
        return math.inf

    def setpoint_loss(self, params: ParamTable) -> tuple[float, FailsafeAction]:
        """COM_OF_LOSS_T and COM_OBL_RC_ACT."""
        return params.get("COM_OF_LOSS_T"), _action(int(params.get("COM_OBL_RC_ACT")))

    def fence(self, params: ParamTable) -> FenceConfig:
        """GF_MAX_HOR_DIST / GF_MAX_VER_DIST / GF_ACTION, COM_FAIL_ACT_T.

        GF_ACTION 0 none, 1 warn, 2 hold, 3 return, 4 terminate, 5 land; uploaded items are enforced whenever
        it is not 0.
        """
        code = int(params.get("GF_ACTION"))
        action = {
            0: FailsafeAction.NONE,
            1: FailsafeAction.WARN,
            3: FailsafeAction.RTL,
            4: FailsafeAction.TERMINATE,
            5: FailsafeAction.LAND,
        }.get(code, FailsafeAction.HOLD)
        if self.kind == "rover" and action is FailsafeAction.LAND:
            action = FailsafeAction.HOLD
        hor = params.get("GF_MAX_HOR_DIST")
        ver = params.get("GF_MAX_VER_DIST") if self.kind == "quad" else 0.0
        return FenceConfig(
            enabled=(hor > 0 or ver > 0) and action is not FailsafeAction.NONE,
            radius_m=hor,
            alt_max_m=ver,
            action=action,
            items=action is not FailsafeAction.NONE,
            delay_s=params.get("COM_FAIL_ACT_T"),
        )

    def gps(self, params: ParamTable) -> tuple[bool, int, float]:
        """SIM_GPS_USED satellites (fewer than 4: no fix, as SIH's SensorGpsSim), SIM_GPS_HDOP."""
        sats = int(params.get("SIM_GPS_USED"))
        if sats < 4:
            return False, sats, 100.0
        return True, sats, params.get("SIM_GPS_HDOP")

    def battery(
        self, params: ParamTable, failed: bool, cells: int
    ) -> tuple[float | None, int | None, str | None]:
        """MAV_CMD_INJECT_FAILURE of the battery (as SIH's BatterySimulator): 3.6 V a cell, 0 %."""
        if failed:
            return 3.6 * cells, 0, "low battery"
        return None, None, None

    def text_gps_prearm(self) -> str:
        """PX4's words without a fix."""
        return "GPS fix too low"

    def takeoff_alt_default_m(self, params: ParamTable) -> float:
        """MIS_TAKEOFF_ALT."""
        return params.get("MIS_TAKEOFF_ALT") if "MIS_TAKEOFF_ALT" in params else 0.0

    def land_speed_mps(self, params: ParamTable, alt_m: float) -> float:
        """MPC_Z_VEL_MAX_DN above 10 m, MPC_LAND_SPEED below."""
        if alt_m > 10.0:
            return params.get("MPC_Z_VEL_MAX_DN")
        return params.get("MPC_LAND_SPEED")

    def rtl_alt_m(self, params: ParamTable) -> float:
        """RTL_RETURN_ALT (rover: 0)."""
        return params.get("RTL_RETURN_ALT") if "RTL_RETURN_ALT" in params else 0.0

    def disarm_delays_s(self, params: ParamTable) -> tuple[float, float]:
        """COM_DISARM_PRFLT and COM_DISARM_LAND."""
        pre = params.get("COM_DISARM_PRFLT")
        land = params.get("COM_DISARM_LAND")
        return (pre if pre > 0 else math.inf), (land if land >= 0 else math.inf)

    def text_prearm(self, reason: str) -> str:
        """PX4 style."""
        return f"Preflight Fail: {reason}"

    def text_mode_change_failed(self, name: str, reason: str) -> str:
        """PX4 style."""
        return f"Switching to {name} is currently not available: {reason}"

    def text_disarmed(self) -> str:
        """PX4 style."""
        return "Disarmed by external command"

    def text_auto_disarm(self, after_landing: bool) -> str:
        """PX4 style."""
        return "Disarmed by landing" if after_landing else "Disarmed by auto preflight disarming"

    def text_fence_breached(self, names: list[str]) -> list[tuple[int, str]]:
        """CRITICAL, one per fence (HealthAndArmingChecks/checks/geofenceCheck.cpp; these end without a tab)."""
        words = {
            "Polygon": "Geofence: approaching or outside geofence",
            "Circle": "Geofence: exceeding maximum distance to Home",
            "Max Alt": "Geofence: exceeding maximum altitude above Home",
        }
        return [(mav.MAV_SEVERITY_CRITICAL, words[n]) for n in names]

    def speed_param(self) -> tuple[str, float]:
        """MPC_XY_VEL_MAX on a multicopter, RO_SPEED_LIM on a rover (m/s)."""
        return ("MPC_XY_VEL_MAX", 1.0) if self.kind == "quad" else ("RO_SPEED_LIM", 1.0)
