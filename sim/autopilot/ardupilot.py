"""ArduPilot Copter / Rover flavour: mode numbers, parameters (cm-based for Copter), semantics.

Copter modes as ``ArduCopter/mode.h`` numbers them; Rover modes as ``Rover/mode.h``. GUIDED accepts
position targets; NAV_TAKEOFF works only in GUIDED when armed (param7 = altitude above home); velocity and
acceleration targets time out after GUID_TIMEOUT while position targets are held; the fence (FENCE_ENABLE,
off by default) acts per FENCE_ACTION (1 = RTL, 2 = LAND, 4 = BRAKE, 0 = report only).
"""

from __future__ import annotations

import math
from types import MappingProxyType

from perimeter_mav.mavwire import ARDUCOPTER_MODES, ARDUROVER_MODES
from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.flavour import (
    Behaviour,
    FailsafeAction,
    FenceConfig,
    Flavour,
    ModeSpec,
    Outcome,
    param_int,
)
from sim.autopilot.params import ParamSpec, ParamTable

_M = mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
_G = _M | mav.MAV_MODE_FLAG_GUIDED_ENABLED
_A = _G | mav.MAV_MODE_FLAG_AUTO_ENABLED

_COPTER = ARDUCOPTER_MODES  # the numbering (perimeter_mav.mavwire, shared with the link)
_ROVER = ARDUROVER_MODES
COPTER_MODES = (
    ModeSpec("STABILIZE", _COPTER["STABILIZE"], Behaviour.MANUAL, True, _M),
    ModeSpec("ACRO", _COPTER["ACRO"], Behaviour.MANUAL, True, _M),
    ModeSpec("ALT_HOLD", _COPTER["ALT_HOLD"], Behaviour.MANUAL, True, _M),
    ModeSpec("AUTO", _COPTER["AUTO"], Behaviour.MISSION, False, _A),
    ModeSpec("GUIDED", _COPTER["GUIDED"], Behaviour.GUIDED, True, _G),
    ModeSpec("LOITER", _COPTER["LOITER"], Behaviour.HOLD, True, _M),
    ModeSpec("RTL", _COPTER["RTL"], Behaviour.RTL, False, _A),
    ModeSpec("LAND", _COPTER["LAND"], Behaviour.LAND, False, _A),
    ModeSpec("POSHOLD", _COPTER["POSHOLD"], Behaviour.HOLD, True, _M),
    ModeSpec("BRAKE", _COPTER["BRAKE"], Behaviour.HOLD, True, _G),
)
ROVER_MODES = (
    ModeSpec("MANUAL", _ROVER["MANUAL"], Behaviour.MANUAL, True, _M),
    ModeSpec("ACRO", _ROVER["ACRO"], Behaviour.MANUAL, True, _M),
    ModeSpec("STEERING", _ROVER["STEERING"], Behaviour.MANUAL, True, _M),
    ModeSpec("HOLD", _ROVER["HOLD"], Behaviour.HOLD, True, _M),
    ModeSpec("LOITER", _ROVER["LOITER"], Behaviour.HOLD, True, _G),
    ModeSpec("AUTO", _ROVER["AUTO"], Behaviour.MISSION, False, _A),
    ModeSpec("RTL", _ROVER["RTL"], Behaviour.RTL, False, _A),
    ModeSpec("SMART_RTL", _ROVER["SMART_RTL"], Behaviour.RTL, False, _A),
    ModeSpec("GUIDED", _ROVER["GUIDED"], Behaviour.GUIDED, True, _G),
)

_COMMON = (
    ParamSpec("SYSID_THISMAV", 1, True, 1, 255, doc="MAVLink system id of this vehicle"),
    ParamSpec("SYSID_MYGCS", 255, True, 1, 255, doc="system id of the GCS the GCS failsafe watches"),
    ParamSpec("ARMING_CHECK", 1, True, 0, 0x7FFFFFFF, doc="pre-arm checks: 0 skips them all, else all run"),
    ParamSpec("FS_GCS_ENABLE", 0, True, 0, 7, doc="GCS heartbeat failsafe: 0 off, 1-3,6 RTL, 4,5,7 LAND"),
    ParamSpec("FS_GCS_TIMEOUT", 5.0, False, 2, 120, doc="GCS failsafe timeout, s"),
    ParamSpec("FENCE_ENABLE", 0, True, 0, 1, doc="geofence on/off"),
    ParamSpec(
        "FENCE_TYPE", 7, True, 0, 15, doc="bit 0 max altitude, bit 1 circle about home, bit 2 uploaded items"
    ),
    ParamSpec("FENCE_RADIUS", 300.0, False, 30, 10000, doc="circular fence radius about home, m"),
    ParamSpec(
        "FENCE_ALT_MAX", 100.0, False, 0, 1000, doc="fence maximum altitude above home, m"
    ),  # (10+ documented; kept)
    ParamSpec("FENCE_ACTION", 1, True, 0, 7, doc="breach action: 0 report, 1 RTL, 2 LAND, 4 BRAKE"),
    ParamSpec("FENCE_MARGIN", 2.0, False, 1, 10, doc="distance avoidance keeps from the fence, m"),
    ParamSpec(
        "AVOID_ENABLE", 3, True, 0, 7, doc="bit 0: stop velocity targets FENCE_MARGIN inside the fence"
    ),
    ParamSpec("FS_THR_ENABLE", 1, True, 0, 7, doc="RC (throttle) failsafe; no RC here: never triggers"),
    ParamSpec("FS_EKF_ACTION", 1, True, 0, 3, doc="EKF failsafe: 1 land, 2 AltHold, 3 land always"),
    ParamSpec("BATT_MONITOR", 4, True, 0, 30, doc="battery monitor type (4: analog voltage and current)"),
    ParamSpec(
        "BATT_CAPACITY", 3300, True, 0, 1000000, doc="battery capacity, mAh (remaining % counts from it)"
    ),
    ParamSpec("BATT_FS_LOW_ACT", 0, True, 0, 7, doc="low-battery failsafe action: 0 none, 1 land, 2 RTL"),
    ParamSpec("SIM_GPS1_ENABLE", 1, True, 0, 1, doc="the simulated GPS on (0: no fix, 3 satellites)"),
    ParamSpec("SIM_GPS1_NUMSATS", 14, True, 0, 50, doc="satellites the simulated GPS sees"),
    ParamSpec("SIM_GPS1_HDOP", 0.7, False, 0.1, 100, doc="perimeter-sim: the simulated GPS's HDOP"),
    ParamSpec(
        "SIM_BATT_VOLTAGE", 0.0, False, 0, 100, doc="perimeter-sim: reported pack voltage (0: the model's)"
    ),
)

COPTER_PARAMS = (
    *_COMMON,
    ParamSpec("BATT_LOW_VOLT", 10.5, False, 0, 100, doc="low-battery voltage of the pack, V (0 off)"),
    ParamSpec("WPNAV_SPEED", 1000.0, False, 10, 2000, "max_speed_xy_mps", 0.01, "horizontal speed, cm/s"),
    ParamSpec("WPNAV_SPEED_UP", 250.0, False, 10, 1000, "max_speed_up_mps", 0.01, "climb speed, cm/s"),
    ParamSpec("WPNAV_SPEED_DN", 150.0, False, 10, 500, "max_speed_down_mps", 0.01, "descent speed, cm/s"),
    ParamSpec("WPNAV_ACCEL", 250.0, False, 50, 500, "max_accel_xy_mps2", 0.01, "horizontal accel, cm/s/s"),
    ParamSpec("WPNAV_ACCEL_Z", 100.0, False, 50, 500, "max_accel_z_mps2", 0.01, "vertical accel, cm/s/s"),
    ParamSpec(
        "ATC_RATE_Y_MAX", 90.0, False, 1, 1080, "max_yaw_rate_radps", math.pi / 180, "max yaw rate, deg/s"
    ),
    ParamSpec("GUID_TIMEOUT", 3.0, False, 0.1, 5, doc="velocity/accel target timeout in GUIDED, s"),
    ParamSpec("RTL_ALT", 1500.0, False, 200, 300000, doc="RTL altitude above home, cm"),
    ParamSpec("LAND_SPEED", 50.0, False, 30, 200, doc="final descent speed, cm/s"),
    ParamSpec("DISARM_DELAY", 10, True, 0, 127, doc="auto-disarm delay when landed, s (0 off)"),
    # (Copter's: ArduRover has no GPS_HDOP_GOOD, its arming check holds HDOP to a fixed 2.5)
    ParamSpec("GPS_HDOP_GOOD", 140, True, 100, 900, doc="pre-arm HDOP limit x 100"),
)
ROVER_PARAMS = (
    *_COMMON,
    ParamSpec("BATT_LOW_VOLT", 0.0, False, 0, 100, doc="low-battery voltage of the pack, V (0 off)"),
    ParamSpec(
        "FS_ACTION", 2, True, 0, 6, doc="Rover failsafe action: 0 nothing, 1 RTL, 2 hold, 3/4 SmartRTL"
    ),
    ParamSpec("CRUISE_SPEED", 2.0, False, 0.1, 100, "max_speed_mps", 1.0, "speed, m/s"),
    ParamSpec("WP_SPEED", 0.0, False, 0, 100, doc="waypoint speed, m/s (0: CRUISE_SPEED)"),
    ParamSpec("ATC_ACCEL_MAX", 1.0, False, 0.1, 10, "max_accel_mps2", 1.0, "acceleration, m/s/s"),
    ParamSpec(
        "ATC_STR_RAT_MAX", 120.0, False, 1, 1000, "max_yaw_rate_radps", math.pi / 180, "max turn rate, deg/s"
    ),
)


class ArduPilotFlavour(Flavour):
    """ArduPilot Copter (``kind="quad"``) or Rover (``kind="rover"``)."""

    name = "ardupilot"
    mav_autopilot = mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    arm_denied_result = mav.MAV_RESULT_FAILED
    sysid_param = "SYSID_THISMAV"
    takeoff_switches_mode = False
    setpoint_takes_off = False
    guided_needs_stream = False
    takeoff_alt_is_amsl = False
    takeoff_spool_s = 0.5  # MOT_SPOOL_TIME default
    mission_refused_when_armed = True
    fence_drops_position_targets = True
    reposition_in_guided = True
    disarm_after_any_landing = False
    prearm_report_period_s = 30.0  # and the first report 30 s after boot
    fence_enable_param = "FENCE_ENABLE"
    set_mode_ack_command = mav.MAVLINK_MSG_ID_SET_MODE
    int_params_bytewise = False
    reports_ekf_status = True
    extra_stream_rates_hz = MappingProxyType({mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 2.0})
    absent_streams = (mav.MAVLINK_MSG_ID_ODOMETRY,)  # ArduPilot only reads ODOMETRY (external navigation)
    firmware_version = (4, 5, 7)
    uid_flavour_bit = 0
    text_ekf_not_ready = "EKF3 still initialising"
    text_armed = "Arming motors"
    text_disarm_in_air = "Disarm: vehicle in air"
    text_landed = "Land complete"
    text_fence_cleared = "Fence breach cleared"
    reports_fence_status = True
    fence_recovery_text = "Manual recovery started"
    fence_give_up_m = 100.0  # AC_FENCE_GIVE_UP_DISTANCE: further out it lands (Copter) / holds (Rover)
    mission_request_id = mav.MAVLINK_MSG_ID_MISSION_REQUEST  # the deprecated one (MissionItemProtocol.cpp)
    mission_busy_result = mav.MAV_MISSION_DENIED
    mission_frame_back = "zero"
    mission_says_errors = True

    def __init__(self, kind: str):
        super().__init__(kind)
        self.fence_check_period_s = 0.04 if kind == "quad" else 0.1  # Copter 25 Hz, Rover 10 Hz
        if kind == "rover":
            self.text_fence_cleared = ""  # Rover says nothing of its fence

    def _modes(self) -> list[ModeSpec]:
        return list(COPTER_MODES if self.kind == "quad" else ROVER_MODES)

    def param_specs(self) -> list[ParamSpec]:
        """Copter or Rover parameter table."""
        return list(COPTER_PARAMS if self.kind == "quad" else ROVER_PARAMS)

    @property
    def initial_mode(self) -> ModeSpec:
        """STABILIZE (Copter) / MANUAL (Rover), as at boot."""
        return self.modes[0]

    def decode_do_set_mode(self, param1: float, param2: float, param3: float) -> int | None:
        """ArduPilot: param1 has the custom-mode flag, param2 is the mode number."""
        if not param_int(param1) & 1:
            return None
        return param_int(param2, -1)

    def failsafe_hold_mode(self) -> ModeSpec:
        """BRAKE on Copter, HOLD on Rover."""
        return self.mode_by_name("BRAKE" if self.kind == "quad" else "HOLD")

    def guided_timeout_s(self, params: ParamTable) -> float:
        """GUID_TIMEOUT (Copter); Rover stops after 3 s too."""
        return params.get("GUID_TIMEOUT") if "GUID_TIMEOUT" in params else 3.0

    def setpoint_loss(self, params: ParamTable) -> tuple[float, FailsafeAction]:
        """ArduPilot has no setpoint-loss mode change: targets just time out (see guided_timeout_s)."""
        return math.inf, FailsafeAction.NONE

    def fence(self, params: ParamTable) -> FenceConfig:
        """FENCE_ENABLE / FENCE_TYPE / FENCE_RADIUS / FENCE_ALT_MAX / FENCE_ACTION / FENCE_MARGIN / AVOID_ENABLE.

        FENCE_ACTION on Copter: 0 report, 1 RTL, 2 land, 3 SmartRTL (here RTL), 4 brake, 5 SmartRTL or land
        (here land); on Rover: 0 report, 1 RTL, 2 hold, 3 / 4 SmartRTL (here RTL), 5 terminate, 6 hold.
        """
        ftype = int(params.get("FENCE_TYPE"))
        code = int(params.get("FENCE_ACTION"))
        if self.kind == "quad":
            table = {
                0: FailsafeAction.WARN,
                2: FailsafeAction.LAND,
                4: FailsafeAction.HOLD,
                5: FailsafeAction.LAND,
            }
        else:
            table = {
                0: FailsafeAction.WARN,
                2: FailsafeAction.HOLD,
                5: FailsafeAction.TERMINATE,
                6: FailsafeAction.HOLD,
            }
        on = params.get("FENCE_ENABLE") >= 1
        return FenceConfig(
            enabled=on,
            radius_m=params.get("FENCE_RADIUS") if ftype & 2 else 0.0,
            alt_max_m=params.get("FENCE_ALT_MAX") if (ftype & 1 and self.kind == "quad") else 0.0,
            action=table.get(code, FailsafeAction.RTL),
            items=on and bool(ftype & 4),
            margin_m=params.get("FENCE_MARGIN"),
            avoid=bool(int(params.get("AVOID_ENABLE")) & 1),
        )

    def gcs_failsafe(self, params: ParamTable) -> tuple[int, float, FailsafeAction]:
        """FS_GCS_ENABLE with SYSID_MYGCS heartbeats and FS_GCS_TIMEOUT (Rover: the action is FS_ACTION)."""
        mode = int(params.get("FS_GCS_ENABLE"))
        if mode == 0:
            action = FailsafeAction.NONE
        elif self.kind == "rover":
            action = {0: FailsafeAction.WARN, 1: FailsafeAction.RTL, 3: FailsafeAction.RTL}.get(
                int(params.get("FS_ACTION")), FailsafeAction.HOLD
            )
        elif mode in (4, 5, 7):
            action = FailsafeAction.LAND
        else:
            action = FailsafeAction.RTL
        return int(params.get("SYSID_MYGCS")), params.get("FS_GCS_TIMEOUT"), action

    def gps(self, params: ParamTable) -> tuple[bool, int, float]:
        """SIM_GPS1_ENABLE (0: no fix, 3 satellites, as SITL), SIM_GPS1_NUMSATS, SIM_GPS1_HDOP."""
        if params.get("SIM_GPS1_ENABLE") < 1:
            return False, 3, 100.0
        return True, int(params.get("SIM_GPS1_NUMSATS")), params.get("SIM_GPS1_HDOP")

    def battery(
        self, params: ParamTable, failed: bool, cells: int
    ) -> tuple[float | None, int | None, str | None]:
        """SIM_BATT_VOLTAGE (0: the model's): the reported voltage; below BATT_LOW_VOLT pre-arm fails.

        Remaining % is ArduPilot's coulomb count from BATT_CAPACITY, which a voltage does not change.
        """
        v = params.get("SIM_BATT_VOLTAGE")
        low = params.get("BATT_LOW_VOLT")
        if v > 0 and low > 0 and v < low:
            return v, None, "Battery 1 low voltage failsafe"
        return (v if v > 0 else None), None, None

    def text_gps_prearm(self) -> str:
        """ArduPilot's words without a fix."""
        return "GPS 1: Bad fix"

    def takeoff_alt_default_m(self, params: ParamTable) -> float:
        """ArduPilot needs param7; a zero/NaN altitude falls back to 1 m (PILOT_TKOFF_ALT-like)."""
        return 1.0

    def land_speed_mps(self, params: ParamTable, alt_m: float) -> float:
        """WPNAV_SPEED_DN above 10 m, LAND_SPEED below."""
        if alt_m > 10.0:
            return params.get("WPNAV_SPEED_DN") * 0.01
        return params.get("LAND_SPEED") * 0.01

    def rtl_alt_m(self, params: ParamTable) -> float:
        """RTL_ALT in metres (Rover: 0)."""
        return params.get("RTL_ALT") * 0.01 if "RTL_ALT" in params else 0.0

    def disarm_delays_s(self, params: ParamTable) -> tuple[float, float]:
        """DISARM_DELAY on the ground; immediate (0.5 s land detector) after LAND."""
        d = params.get("DISARM_DELAY") if "DISARM_DELAY" in params else 0.0
        return (d if d > 0 else math.inf), 0.5

    def text_prearm(self, reason: str) -> str:
        """ArduPilot style: ``PreArm: ...`` / ``Arm: ...``."""
        return f"PreArm: {reason}"

    def text_mode_change_failed(self, name: str, reason: str) -> str:
        """ArduPilot style mode-change failure."""
        return f"Mode change to {name} failed: {reason}"

    def text_disarmed(self) -> str:
        """ArduPilot says this for every disarm (``AP_Arming_Copter::disarm``)."""
        return "Disarming motors"

    def text_auto_disarm(self, after_landing: bool) -> str:
        """The same words for an automatic disarm (DISARM_DELAY, after LAND)."""
        return "Disarming motors"

    def text_fence_breached(self, names: list[str]) -> list[tuple[int, str]]:
        """Copter: NOTICE "Polygon fence breached", "Max Alt and Polygon fences breached".

        As AC_Fence's print_fence_message; Rover says nothing (its FENCE_STATUS and SYS_STATUS do).
        """
        if self.kind == "rover" or not names:
            return []
        joined = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
        plural = "s" if len(names) > 1 else ""
        return [(mav.MAV_SEVERITY_NOTICE, f"{joined} fence{plural} breached")]

    def speed_param(self) -> tuple[str, float]:
        """WPNAV_SPEED (cm/s) on Copter, CRUISE_SPEED (m/s) on Rover."""
        return ("WPNAV_SPEED", 100.0) if self.kind == "quad" else ("CRUISE_SPEED", 1.0)

    def message_interval_refusal(self, msg_id: int) -> Outcome:
        """DENIED, saying so: ``GCS_MAVLINK::set_message_interval`` has no ap_message for it (SITL's words)."""
        return Outcome(
            mav.MAV_RESULT_DENIED, f"No ap_message for mavlink id ({msg_id})", mav.MAV_SEVERITY_INFO
        )
