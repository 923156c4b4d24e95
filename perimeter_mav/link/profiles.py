"""Autopilot profiles: everything that differs between ArduPilot and PX4, copters and rovers, in one place.

Neither the runner nor the link branches on the flavour; they ask the vehicle's :class:`AutopilotProfile`
(:func:`profile_for`, from the heartbeat's ``autopilot`` and ``type``):

- readiness before arming: the autopilot's own pre-arm verdict (SYS_STATUS ``PREARM_CHECK`` health, where
  the stack reports it) and an EKF origin (GPS_GLOBAL_ORIGIN or HOME_POSITION); the words it uses for a
  failed check (``PreArm:`` on ArduPilot, ``Preflight Fail`` / ``Arming denied`` on PX4);
- the arming and takeoff sequence: ArduPilot enters GUIDED, arms, sends NAV_TAKEOFF and must receive no
  position target until the climb is done (a target before lift-off cancels the takeoff and the copter
  idles until it disarms itself); PX4 needs setpoints streaming before it accepts OFFBOARD, then arms and
  takes off on the setpoint itself;
- the mode numbers (:class:`ModeNumbering`: ArduPilot's per-vehicle tables, PX4's main and sub mode) and how
  DO_SET_MODE carries them; the hold mode a game ends in (Copter BRAKE, Rover HOLD, PX4 AUTO.LOITER);
- how a telemetry rate is asked for when SET_MESSAGE_INTERVAL is refused (ArduPilot: REQUEST_DATA_STREAM
  for the stream group that carries the message; PX4 has no such fallback);
- the speed parameters and their units (ArduCopter WPNAV_SPEED in cm/s, the rest in m/s);
- the autopilot's own link-loss failsafe, armed for the game when the scenario asks for it
  (``[control] gcs_failsafe``): ArduPilot FS_GCS_ENABLE (and Rover FS_ACTION), PX4 COM_OBL_RC_ACT;
- the fence on the autopilot (:meth:`AutopilotProfile.fence_params`): which parameters enable an uploaded
  inclusion circle with a ceiling and choose the breach action (ArduPilot FENCE_TYPE bit 2 "polygon",
  which covers the uploaded circles, FENCE_ALT_MAX, FENCE_ACTION, FENCE_ENABLE last; PX4 GF_ACTION and
  GF_MAX_VER_DIST, the uploaded circle being always on), and the words it reports a breach in (ArduCopter
  "Polygon fence breached", PX4 "Geofence: approaching or outside geofence"; ArduPilot Rover says nothing:
  FENCE_STATUS and SYS_STATUS tell);
- how integer parameters travel in PARAM_VALUE / PARAM_SET (PX4 bytewise, ArduPilot as a float of the
  value), and what the preflight reads: the failsafes (RC, GCS, battery) and the GPS limits.

Parameter names are those of ArduPilot 4.7 (``ArduCopter/Parameters.cpp``, ``libraries/AC_WPNav``,
``Rover/Parameters.cpp``) and PX4 1.18 (``commander_params.yaml``, ``rovercontrol_params.yaml``).
"""

from __future__ import annotations

import functools
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol, cast

from perimeter_mav.mavwire import ARDUCOPTER_MODES, ARDUROVER_MODES, PX4_AUTO_SUB, PX4_MAIN
from perimeter_mav.mavwire import mavlink2 as M

if TYPE_CHECKING:
    from perimeter_mav.link.telemetry_state import SysStatus

TakeoffKind = Literal["command", "setpoint", "none"]
SetpointForm = Literal["velocity", "position_velocity"]
GcsFailsafe = Literal["off", "land", "rtl"]
GCS_FAILSAFE_CHOICES: tuple[str, ...] = ("off", "land", "rtl")
FenceAction = Literal["land", "rtl", "hold"]
FENCE_ACTION_CHOICES: tuple[str, ...] = ("land", "rtl", "hold")

Flavour = Literal["ardupilot", "px4"]

# ArduPilot custom modes (Copter / Rover numbering: ArduCopter/mode.h, Rover/mode.h)
_PX4_MAIN_NAMES = {v: k for k, v in PX4_MAIN.items()}
_PX4_AUTO_SUB_NAMES = {v: k for k, v in PX4_AUTO_SUB.items()}
_CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class ModeNumbering(Protocol):
    """How one autopilot numbers its modes in HEARTBEAT ``custom_mode`` and sets them with DO_SET_MODE."""

    @property
    def names(self) -> tuple[str, ...]:
        """The mode names accepted (for an error that lists them)."""
        ...

    def number(self, name: str) -> tuple[int, int] | None:
        """``(custom_mode, mask)``: a heartbeat is in mode ``name`` when its custom_mode & mask equals it."""
        ...

    def name_of(self, custom_mode: int) -> str:
        """The name of a heartbeat's custom_mode (``?N`` when unknown)."""
        ...

    def set_mode_params(self, name: str) -> tuple[float, ...] | None:
        """The DO_SET_MODE parameters that set mode ``name`` (None: no such mode)."""
        ...


@dataclass(frozen=True, slots=True)
class ArduPilotModes:
    """ArduPilot's numbering: custom_mode is the mode's number, compared whole; DO_SET_MODE param 2."""

    numbers: Mapping[str, int]
    names_by_number: Mapping[int, str]

    @classmethod
    def of(cls, numbers: Mapping[str, int]) -> ArduPilotModes:
        """The numbering of one vehicle type's table (name -> number)."""
        names: dict[int, str] = {}
        for name, number in numbers.items():
            names.setdefault(number, name)
        return cls(numbers, names)

    @property
    def names(self) -> tuple[str, ...]:
        """The table's names."""
        return tuple(self.numbers)

    def number(self, name: str) -> tuple[int, int] | None:
        """The mode's number, all 32 bits compared."""
        number = self.numbers.get(name)
        return None if number is None else (number, 0xFFFFFFFF)

    def name_of(self, custom_mode: int) -> str:
        """The table's name of ``custom_mode``."""
        return self.names_by_number.get(custom_mode, f"?{custom_mode}")

    def set_mode_params(self, name: str) -> tuple[float, ...] | None:
        """``(custom mode flag, number)``."""
        number = self.numbers.get(name)
        return None if number is None else (_CUSTOM, number)


@dataclass(frozen=True, slots=True)
class Px4Modes:
    """PX4's numbering: a main mode and, under AUTO, a sub mode (``AUTO.LOITER``); DO_SET_MODE params 2, 3."""

    @property
    def names(self) -> tuple[str, ...]:
        """The main modes, and AUTO's sub modes as ``AUTO.SUB``."""
        return (*PX4_MAIN, *(f"AUTO.{sub}" for sub in PX4_AUTO_SUB))

    @staticmethod
    def main_and_sub(name: str) -> tuple[int, int] | None:
        """``(main, sub)`` of a name such as ``OFFBOARD`` or ``AUTO.LOITER`` (None: not a PX4 mode)."""
        main_name, _, sub_name = name.partition(".")
        main = PX4_MAIN.get(main_name)
        sub = PX4_AUTO_SUB.get(sub_name) if sub_name else 0
        return None if main is None or sub is None else (main, sub)

    def number(self, name: str) -> tuple[int, int] | None:
        """``main << 16 | sub << 24``; the low 16 bits (unused by PX4) are not compared."""
        got = self.main_and_sub(name)
        return None if got is None else ((got[0] << 16) | (got[1] << 24), 0xFFFF0000)

    def name_of(self, custom_mode: int) -> str:
        """``MAIN`` or ``AUTO.SUB`` (``?main.sub`` parts when unknown)."""
        return px4_mode_name(custom_mode)

    def set_mode_params(self, name: str) -> tuple[float, ...] | None:
        """``(custom mode flag, main, sub)``."""
        got = self.main_and_sub(name)
        return None if got is None else (_CUSTOM, *got)


@functools.lru_cache(maxsize=256)
def px4_mode_name(custom_mode: int) -> str:
    """Name of a PX4 custom_mode value (cached: the runner asks for both vehicles' modes every tick)."""
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    name = _PX4_MAIN_NAMES.get(main, f"?{main}")
    if main == PX4_MAIN["AUTO"]:
        name += "." + _PX4_AUTO_SUB_NAMES.get(sub, f"?{sub}")
    return name


COPTER_MODES = ArduPilotModes.of(ARDUCOPTER_MODES)
ROVER_MODES = ArduPilotModes.of(ARDUROVER_MODES)
PX4_MODES = Px4Modes()

# ArduPilot's stream groups (REQUEST_DATA_STREAM) for the messages a game needs
_ARDUPILOT_DATA_STREAMS = {
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: M.MAV_DATA_STREAM_POSITION,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: M.MAV_DATA_STREAM_POSITION,
    M.MAVLINK_MSG_ID_ATTITUDE: M.MAV_DATA_STREAM_EXTRA1,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: M.MAV_DATA_STREAM_EXTRA1,
}

_SLOW_COMMON = (
    M.MAVLINK_MSG_ID_ATTITUDE,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    M.MAVLINK_MSG_ID_GPS_RAW_INT,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    M.MAVLINK_MSG_ID_VFR_HUD,
)


@dataclass(frozen=True, slots=True)
class FailsafeParam:
    """One failsafe the preflight reports: its kind, the parameter, and which values mean "off"."""

    kind: str  # "RC", "GCS", "battery", "offboard loss", "EKF"
    param: str
    off_values: tuple[float, ...] = (0.0,)
    words: Mapping[int, str] | None = None  # value -> what it does (None: the number only)


@dataclass(frozen=True, slots=True)
class FenceSetup:
    """How one stack enables an uploaded inclusion circle with a ceiling, and acts on a breach."""

    action_param: str  # FENCE_ACTION / GF_ACTION
    actions: Mapping[str, float]  # the scenario's choice -> the parameter's value
    altitude_param: str | None  # the ceiling above home (None: not for this vehicle)
    fixed: Mapping[str, float]  # set as they are (ArduPilot FENCE_TYPE)
    enable_param: str | None  # set to 1 last (None: the uploaded fence is always on)
    margin_param: str | None  # how far inside the autopilot keeps the vehicle (ArduPilot FENCE_MARGIN)
    breach_pattern: str  # regular expression of the STATUSTEXT that reports a breach ("" : none)


@dataclass(frozen=True, slots=True)
class AutopilotProfile:
    """How one autopilot and vehicle type is flown (see the module docstring)."""

    key: str  # "ardupilot-copter", "ardupilot-rover", "px4-multicopter", "px4-rover"
    is_air: bool
    modes: ModeNumbering  # the mode numbers of the heartbeat and of DO_SET_MODE
    guided_mode: str  # the mode that follows external setpoints
    hold_mode: str  # where the vehicle is left at the end, or when the other one failed
    land_mode: str  # the mode that lands it where it is (an air vehicle after the identification)
    rtl_mode: str  # the mode that returns it home (and lands an air vehicle there)
    stream_before_guided: bool  # setpoints must already stream before the guided mode is accepted
    takeoff: TakeoffKind  # "command": NAV_TAKEOFF; "setpoint": a target above takes off; "none": rover
    setpoints_during_takeoff: bool  # False: a target before the climb is done cancels the takeoff
    prearm_prefixes: tuple[str, ...]  # how the autopilot words a failed pre-arm check
    speed_params: tuple[tuple[str, float], ...]  # (name, factor from m/s to the parameter's unit)
    gcs_failsafe_params: dict[str, dict[str, float]]  # scenario choice -> parameters to set for the game
    ekf_status: bool = False  # ArduPilot: readiness also needs EKF_STATUS_REPORT to show an absolute position
    #: PX4 gives its pre-arm verdict in SYS_STATUS's PREARM_CHECK health bit alone, set while the current mode
    #: could arm (``health_report.can_arm_mode_flags``), never in the present / enabled masks
    #: (src/modules/mavlink/streams/SYS_STATUS.hpp)
    prearm_health_only: bool = False
    #: REQUEST_DATA_STREAM group per message id, asked for where SET_MESSAGE_INTERVAL is refused (ArduPilot)
    data_streams: Mapping[int, int] | None = None
    max_stream_hz: float = 50.0  # fastest telemetry the stack streams (ArduPilot: below its main loop rate)
    slow_streams: tuple[int, ...] = ()  # default streams this stack has that the runner slows on its link
    #: how velocity-mode game commands are sent: "velocity" (velocity only) or "position_velocity" (a
    #: reference advancing at the commanded velocity, with the velocity as feed-forward)
    setpoint_form: SetpointForm = "velocity"
    #: the runner trims the commanded speed by the speed the vehicle reports (a stack whose own speed loop
    #: does not hold the commanded speed)
    speed_trim: bool = False
    #: a ground vehicle that cannot turn on the spot is lined up behind its start point, along its first
    #: move, before the game (``[intruder] approach_m``); only where its position control can then reach the
    #: start point within the start tolerance (ArduPilot Rover stops within WP_RADIUS, 2 m, of a target)
    line_up: bool = False
    fence: FenceSetup | None = None  # the fence on the autopilot (None: the runner's own check only)
    #: integer parameters' bytes in PARAM_VALUE's float (PX4: MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
    params_bytewise: bool = False
    failsafes: tuple[FailsafeParam, ...] = ()  # what the preflight reports as on / off
    hdop_limit_param: str | None = None  # the stack's HDOP limit (ArduPilot GPS_HDOP_GOOD, x100)
    min_sats_param: str | None = None  # the satellites the estimator needs (PX4 EKF2_REQ_NSATS)
    #: the battery: (low-voltage threshold of the pack, V), or per cell (PX4: BAT1_V_EMPTY x BAT1_N_CELLS)
    battery_low_params: tuple[str, ...] = ()
    #: the remaining % is a count of what was drawn since boot from a capacity parameter (ArduPilot: 100 % at
    #: boot whatever the pack), not an estimate of the pack
    battery_pct_counted: str | None = None

    @property
    def flavour(self) -> Flavour:
        """``"ardupilot"`` or ``"px4"``."""
        return cast(Flavour, self.key.split("-", 1)[0])

    def speed_limits(self, speed_mps: float) -> dict[str, float]:
        """The parameters that cap the vehicle at ``speed_mps``, in their own units."""
        return {name: speed_mps * factor for name, factor in self.speed_params}

    def prearm_verdict(self, status: SysStatus | None) -> bool | None:
        """The autopilot's own pre-arm verdict from its SYS_STATUS (None: it gives none, or none yet)."""
        if status is None:
            return None
        verdict = status.prearm_ok
        if verdict is None and self.prearm_health_only:
            return bool(status.health & M.MAV_SYS_STATUS_PREARM_CHECK)
        return verdict

    def is_prearm_text(self, text: str) -> bool:
        """Whether a STATUSTEXT is the autopilot explaining why it cannot arm."""
        return text.startswith(self.prearm_prefixes)

    def is_fence_breach_text(self, text: str) -> bool:
        """Whether a STATUSTEXT is the autopilot reporting a fence breach (its own words)."""
        return (
            self.fence is not None
            and bool(self.fence.breach_pattern)
            and _breach_re(self.fence.breach_pattern).search(text) is not None
        )

    def fence_params(self, action: str, altitude_m: float) -> dict[str, float]:
        """The parameters that enable the uploaded fence, in the order to set them (the enable last).

        A ceiling ``altitude_m`` above home and ``action`` on a breach; empty without a fence setup.
        """
        f = self.fence
        if f is None:
            return {}
        values = dict(f.fixed)
        if f.altitude_param is not None:
            values[f.altitude_param] = altitude_m
        values[f.action_param] = f.actions[action]
        if f.enable_param is not None:
            values[f.enable_param] = 1.0
        return values


@functools.lru_cache(maxsize=8)
def _breach_re(pattern: str) -> re.Pattern[str]:
    return re.compile(pattern)


# ArduPilot: FENCE_TYPE bit 2 ("polygon") enables the uploaded inclusion circles (bit 1 would be FENCE_RADIUS
# about home), bit 0 the ceiling FENCE_ALT_MAX; the breach is "Polygon fence breached" (AC_Fence.cpp)
_AP_COPTER_FENCE = FenceSetup(
    action_param="FENCE_ACTION",
    actions={"land": 2.0, "rtl": 1.0, "hold": 4.0},  # 4: brake, or land
    altitude_param="FENCE_ALT_MAX",
    fixed={"FENCE_TYPE": 5.0},
    enable_param="FENCE_ENABLE",
    margin_param="FENCE_MARGIN",
    breach_pattern=r"fences? breached$",
)
_AP_ROVER_FENCE = FenceSetup(
    action_param="FENCE_ACTION",
    actions={"land": 2.0, "rtl": 1.0, "hold": 2.0},  # a rover "lands" by holding
    altitude_param=None,
    fixed={"FENCE_TYPE": 4.0},
    enable_param="FENCE_ENABLE",
    margin_param="FENCE_MARGIN",
    breach_pattern=r"fences? breached$",  # (Rover says nothing: FENCE_STATUS tells)
)
# PX4: an uploaded circle is on as long as it holds home; GF_ACTION 5 land, 3 return, 2 hold (geofenceCheck.cpp)
_PX4_BREACH = r"^Geofence: (approaching or outside|exceeding)"
_PX4_MC_FENCE = FenceSetup(
    action_param="GF_ACTION",
    actions={"land": 5.0, "rtl": 3.0, "hold": 2.0},
    altitude_param="GF_MAX_VER_DIST",
    fixed={},
    enable_param=None,
    margin_param=None,
    breach_pattern=_PX4_BREACH,
)
_PX4_ROVER_FENCE = FenceSetup(
    action_param="GF_ACTION",
    actions={"land": 2.0, "rtl": 3.0, "hold": 2.0},
    altitude_param=None,
    fixed={},
    enable_param=None,
    margin_param=None,
    breach_pattern=_PX4_BREACH,
)
_AP_COPTER_FAILSAFES = (
    FailsafeParam(
        "RC", "FS_THR_ENABLE", words={1: "RTL", 3: "land", 4: "SmartRTL", 5: "SmartRTL", 7: "brake"}
    ),
    FailsafeParam(
        "GCS", "FS_GCS_ENABLE", words={1: "RTL", 3: "SmartRTL", 4: "SmartRTL", 5: "land", 7: "brake"}
    ),
    FailsafeParam("battery", "BATT_FS_LOW_ACT", words={1: "land", 2: "RTL", 3: "SmartRTL", 5: "terminate"}),
    FailsafeParam("EKF", "FS_EKF_ACTION", words={1: "land", 2: "AltHold", 3: "land"}),
)
_AP_ROVER_FAILSAFES = (
    FailsafeParam("RC", "FS_THR_ENABLE", words={1: "FS_ACTION", 2: "FS_ACTION"}),
    FailsafeParam("GCS", "FS_GCS_ENABLE", words={1: "FS_ACTION", 2: "FS_ACTION"}),
    FailsafeParam("battery", "BATT_FS_LOW_ACT", words={1: "RTL", 2: "hold", 3: "SmartRTL", 5: "terminate"}),
    FailsafeParam(
        "action", "FS_ACTION", words={1: "RTL", 2: "hold", 3: "SmartRTL", 4: "SmartRTL", 5: "terminate"}
    ),
)
_PX4_FAILSAFES = (
    FailsafeParam(
        "RC", "NAV_RCL_ACT", words={1: "hold", 2: "return", 3: "land", 5: "terminate", 6: "disarm"}
    ),
    FailsafeParam(
        "GCS", "NAV_DLL_ACT", words={1: "hold", 2: "return", 3: "land", 5: "terminate", 6: "disarm"}
    ),
    FailsafeParam("battery", "COM_LOW_BAT_ACT", words={2: "land", 3: "return, then land"}),
    FailsafeParam(
        "offboard loss",
        "COM_OBL_RC_ACT",
        off_values=(),
        words={0: "position", 1: "altitude", 2: "manual", 3: "return", 4: "land", 5: "hold", 6: "terminate"},
    ),
)

ARDUPILOT_COPTER = AutopilotProfile(
    key="ardupilot-copter",
    is_air=True,
    modes=COPTER_MODES,
    guided_mode="GUIDED",
    hold_mode="BRAKE",
    land_mode="LAND",
    rtl_mode="RTL",
    stream_before_guided=False,
    takeoff="command",
    setpoints_during_takeoff=False,
    prearm_prefixes=("PreArm:", "Arm:"),
    speed_params=(("WPNAV_SPEED", 100.0), ("WPNAV_SPEED_UP", 100.0), ("WPNAV_SPEED_DN", 100.0)),
    # FS_GCS_ENABLE 5: always land; 1: always RTL (SYSID_MYGCS must be our 255, the default)
    gcs_failsafe_params={"land": {"FS_GCS_ENABLE": 5.0}, "rtl": {"FS_GCS_ENABLE": 1.0}},
    ekf_status=True,
    data_streams=_ARDUPILOT_DATA_STREAMS,
    slow_streams=_SLOW_COMMON,  # ArduPilot has no ODOMETRY stream (it says "No ap_message for ... 331")
    fence=_AP_COPTER_FENCE,
    failsafes=_AP_COPTER_FAILSAFES,
    hdop_limit_param="GPS_HDOP_GOOD",
    battery_low_params=("BATT_LOW_VOLT",),
    battery_pct_counted="BATT_CAPACITY",
)
ARDUPILOT_ROVER = AutopilotProfile(
    key="ardupilot-rover",
    is_air=False,
    modes=ROVER_MODES,
    guided_mode="GUIDED",
    hold_mode="HOLD",
    land_mode="HOLD",  # a rover does not land: it stops
    rtl_mode="RTL",
    stream_before_guided=False,
    takeoff="none",
    setpoints_during_takeoff=True,
    prearm_prefixes=("PreArm:", "Arm:"),
    speed_params=(("CRUISE_SPEED", 1.0), ("WP_SPEED", 1.0)),
    # Rover: FS_GCS_ENABLE 1 with FS_ACTION 2 (hold) or 1 (RTL)
    gcs_failsafe_params={
        "land": {"FS_GCS_ENABLE": 1.0, "FS_ACTION": 2.0},
        "rtl": {"FS_GCS_ENABLE": 1.0, "FS_ACTION": 1.0},
    },
    ekf_status=True,
    data_streams=_ARDUPILOT_DATA_STREAMS,
    max_stream_hz=25.0,  # Rover's SCHED_LOOP_RATE is 50 Hz: faster requests are refused as "too fast"
    slow_streams=_SLOW_COMMON,
    fence=_AP_ROVER_FENCE,
    failsafes=_AP_ROVER_FAILSAFES,
    hdop_limit_param=None,  # ArduRover has no GPS_HDOP_GOOD (its arming check: a fixed 2.5)
    battery_low_params=("BATT_LOW_VOLT",),
    battery_pct_counted="BATT_CAPACITY",
)
PX4_MULTICOPTER = AutopilotProfile(
    key="px4-multicopter",
    is_air=True,
    modes=PX4_MODES,
    guided_mode="OFFBOARD",
    hold_mode="AUTO.LOITER",
    land_mode="AUTO.LAND",
    rtl_mode="AUTO.RTL",
    stream_before_guided=True,
    takeoff="setpoint",
    setpoints_during_takeoff=True,
    prearm_prefixes=("Preflight Fail", "Arming denied", "Preflight"),
    prearm_health_only=True,
    speed_params=(("MPC_XY_VEL_MAX", 1.0), ("MPC_Z_VEL_MAX_UP", 1.0), ("MPC_Z_VEL_MAX_DN", 1.0)),
    # offboard loss is always watched by PX4 (COM_OF_LOSS_T); the action: 4 land, 3 return
    gcs_failsafe_params={"land": {"COM_OBL_RC_ACT": 4.0}, "rtl": {"COM_OBL_RC_ACT": 3.0}},
    slow_streams=(*_SLOW_COMMON, M.MAVLINK_MSG_ID_ODOMETRY),
    # PX4 tracks a velocity-only setpoint on its estimated velocity, which in SIH lags and drifts (0.8 m/s
    # commanded gave 0.74 m/s over ground, 0.62 m/s while turning); a reference position moving at that
    # velocity, with the velocity as feed-forward, gave 0.80 m/s (docs/runner.md, "PX4")
    setpoint_form="position_velocity",
    fence=_PX4_MC_FENCE,
    params_bytewise=True,
    failsafes=_PX4_FAILSAFES,
    min_sats_param="EKF2_REQ_NSATS",
    battery_low_params=("BAT1_V_EMPTY", "BAT1_N_CELLS"),
)
PX4_ROVER = AutopilotProfile(
    key="px4-rover",
    is_air=False,
    modes=PX4_MODES,
    guided_mode="OFFBOARD",
    hold_mode="AUTO.LOITER",
    land_mode="AUTO.LOITER",  # a rover does not land: it stops
    rtl_mode="AUTO.RTL",
    stream_before_guided=True,
    takeoff="none",
    setpoints_during_takeoff=True,
    prearm_prefixes=("Preflight Fail", "Arming denied", "Preflight"),
    prearm_health_only=True,
    speed_params=(("RO_SPEED_LIM", 1.0),),
    gcs_failsafe_params={"land": {"COM_OBL_RC_ACT": 5.0}, "rtl": {"COM_OBL_RC_ACT": 3.0}},
    slow_streams=(*_SLOW_COMMON, M.MAVLINK_MSG_ID_ODOMETRY),
    # PX4 rovers drive to an offboard position at their own cruise speed (the velocity is ignored), and
    # hold a velocity setpoint's speed only as well as their speed loop is tuned: the SIH ackermann rover
    # (RO_SPEED_P 0.001, feed-forward only) drove 1.3 m/s for 0.8 commanded. Velocity, trimmed.
    speed_trim=True,
    line_up=True,  # the SIH ackermann rover lost 3 s turning round at the start without it
    fence=_PX4_ROVER_FENCE,
    params_bytewise=True,
    failsafes=_PX4_FAILSAFES,
    min_sats_param="EKF2_REQ_NSATS",
    battery_low_params=("BAT1_V_EMPTY", "BAT1_N_CELLS"),
)
PROFILES: dict[str, AutopilotProfile] = {
    p.key: p for p in (ARDUPILOT_COPTER, ARDUPILOT_ROVER, PX4_MULTICOPTER, PX4_ROVER)
}

_GROUND_TYPES = (M.MAV_TYPE_GROUND_ROVER, M.MAV_TYPE_SURFACE_BOAT)


class UnsupportedAutopilotError(ValueError):
    """A heartbeat from an autopilot or vehicle type the runner has no profile for."""


def is_ground_type(mav_type: int) -> bool:
    """Whether a heartbeat's MAV_TYPE is a ground vehicle (rover, boat)."""
    return mav_type in _GROUND_TYPES


def find_profile(autopilot: int, mav_type: int) -> AutopilotProfile | None:
    """The profile of a vehicle from its heartbeat's ``autopilot`` and ``type`` fields (None: no profile)."""
    ground = mav_type in _GROUND_TYPES
    if autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ARDUPILOT_ROVER if ground else ARDUPILOT_COPTER
    if autopilot == M.MAV_AUTOPILOT_PX4:
        return PX4_ROVER if ground else PX4_MULTICOPTER
    return None


def profile_for(autopilot: int, mav_type: int) -> AutopilotProfile:
    """As :func:`find_profile`; raises :class:`UnsupportedAutopilotError` where there is none."""
    profile = find_profile(autopilot, mav_type)
    if profile is None:
        raise UnsupportedAutopilotError(
            f"autopilot type {autopilot} (MAV_AUTOPILOT) is not supported: accepted ArduPilot (3) and PX4 (12)"
        )
    return profile


def modes_for(autopilot: int, mav_type: int) -> ModeNumbering:
    """The mode numbering of a heartbeat: its profile's.

    A stack without a profile (which the runner refuses to fly) is read with ArduPilot's Copter or Rover
    numbering by its type, so that a link to it still names and sets modes.
    """
    profile = find_profile(autopilot, mav_type)
    if profile is not None:
        return profile.modes
    return ROVER_MODES if mav_type in _GROUND_TYPES else COPTER_MODES
