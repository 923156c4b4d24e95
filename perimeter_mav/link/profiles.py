"""Autopilot profiles: everything that differs between ArduPilot and PX4, copters and rovers, in one place.

The runner never branches on the flavour; it asks the vehicle's :class:`AutopilotProfile`:

- readiness before arming: the autopilot's own pre-arm verdict (SYS_STATUS ``PREARM_CHECK`` health, where
  the stack reports it) and an EKF origin (GPS_GLOBAL_ORIGIN or HOME_POSITION); the words it uses for a
  failed check (``PreArm:`` on ArduPilot, ``Preflight Fail`` / ``Arming denied`` on PX4);
- the arming and takeoff sequence: ArduPilot enters GUIDED, arms, sends NAV_TAKEOFF and must receive no
  position target until the climb is done (a target before lift-off cancels the takeoff and the copter
  idles until it disarms itself); PX4 needs setpoints streaming before it accepts OFFBOARD, then arms and
  takes off on the setpoint itself;
- the hold mode a game ends in (Copter BRAKE, Rover HOLD, PX4 AUTO.LOITER);
- the speed parameters and their units (ArduCopter WPNAV_SPEED in cm/s, the rest in m/s);
- the autopilot's own link-loss failsafe, armed for the game when the scenario asks for it
  (``[control] gcs_failsafe``): ArduPilot FS_GCS_ENABLE (and Rover FS_ACTION), PX4 COM_OBL_RC_ACT.

Parameter names are those of ArduPilot 4.7 (``ArduCopter/Parameters.cpp``, ``libraries/AC_WPNav``,
``Rover/Parameters.cpp``) and PX4 1.18 (``commander_params.yaml``, ``rovercontrol_params.yaml``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from perimeter_mav.mavwire import mavlink2 as M

TakeoffKind = Literal["command", "setpoint", "none"]
SetpointForm = Literal["velocity", "position_velocity"]
GcsFailsafe = Literal["off", "land", "rtl"]
GCS_FAILSAFE_CHOICES: tuple[str, ...] = ("off", "land", "rtl")

_SLOW_COMMON = (
    M.MAVLINK_MSG_ID_ATTITUDE,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    M.MAVLINK_MSG_ID_GPS_RAW_INT,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    M.MAVLINK_MSG_ID_VFR_HUD,
)


@dataclass(frozen=True, slots=True)
class AutopilotProfile:
    """How one autopilot and vehicle type is flown (see the module docstring)."""

    key: str  # "ardupilot-copter", "ardupilot-rover", "px4-multicopter", "px4-rover"
    is_air: bool
    guided_mode: str  # the mode that follows external setpoints
    hold_mode: str  # where the vehicle is left at the end, or when the other one failed
    stream_before_guided: bool  # setpoints must already stream before the guided mode is accepted
    takeoff: TakeoffKind  # "command": NAV_TAKEOFF; "setpoint": a target above takes off; "none": rover
    setpoints_during_takeoff: bool  # False: a target before the climb is done cancels the takeoff
    prearm_prefixes: tuple[str, ...]  # how the autopilot words a failed pre-arm check
    speed_params: tuple[tuple[str, float], ...]  # (name, factor from m/s to the parameter's unit)
    gcs_failsafe_params: dict[str, dict[str, float]]  # scenario choice -> parameters to set for the game
    ekf_status: bool = False  # ArduPilot: readiness also needs EKF_STATUS_REPORT to show an absolute position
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

    @property
    def flavour(self) -> str:
        """``"ardupilot"`` or ``"px4"``."""
        return self.key.split("-", 1)[0]

    def speed_limits(self, speed_mps: float) -> dict[str, float]:
        """The parameters that cap the vehicle at ``speed_mps``, in their own units."""
        return {name: speed_mps * factor for name, factor in self.speed_params}

    def is_prearm_text(self, text: str) -> bool:
        """Whether a STATUSTEXT is the autopilot explaining why it cannot arm."""
        return text.startswith(self.prearm_prefixes)


ARDUPILOT_COPTER = AutopilotProfile(
    key="ardupilot-copter",
    is_air=True,
    guided_mode="GUIDED",
    hold_mode="BRAKE",
    stream_before_guided=False,
    takeoff="command",
    setpoints_during_takeoff=False,
    prearm_prefixes=("PreArm:", "Arm:"),
    speed_params=(("WPNAV_SPEED", 100.0), ("WPNAV_SPEED_UP", 100.0), ("WPNAV_SPEED_DN", 100.0)),
    # FS_GCS_ENABLE 5: always land; 1: always RTL (SYSID_MYGCS must be our 255, the default)
    gcs_failsafe_params={"land": {"FS_GCS_ENABLE": 5.0}, "rtl": {"FS_GCS_ENABLE": 1.0}},
    ekf_status=True,
    slow_streams=_SLOW_COMMON,  # ArduPilot has no ODOMETRY stream (it says "No ap_message for ... 331")
)
ARDUPILOT_ROVER = AutopilotProfile(
    key="ardupilot-rover",
    is_air=False,
    guided_mode="GUIDED",
    hold_mode="HOLD",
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
    max_stream_hz=25.0,  # Rover's SCHED_LOOP_RATE is 50 Hz: faster requests are refused as "too fast"
    slow_streams=_SLOW_COMMON,
)
PX4_MULTICOPTER = AutopilotProfile(
    key="px4-multicopter",
    is_air=True,
    guided_mode="OFFBOARD",
    hold_mode="AUTO.LOITER",
    stream_before_guided=True,
    takeoff="setpoint",
    setpoints_during_takeoff=True,
    prearm_prefixes=("Preflight Fail", "Arming denied", "Preflight"),
    speed_params=(("MPC_XY_VEL_MAX", 1.0), ("MPC_Z_VEL_MAX_UP", 1.0), ("MPC_Z_VEL_MAX_DN", 1.0)),
    # offboard loss is always watched by PX4 (COM_OF_LOSS_T); the action: 4 land, 3 return
    gcs_failsafe_params={"land": {"COM_OBL_RC_ACT": 4.0}, "rtl": {"COM_OBL_RC_ACT": 3.0}},
    slow_streams=(*_SLOW_COMMON, M.MAVLINK_MSG_ID_ODOMETRY),
    # PX4 tracks a velocity-only setpoint on its estimated velocity, which in SIH lags and drifts (0.8 m/s
    # commanded gave 0.74 m/s over ground, 0.62 m/s while turning); a reference position moving at that
    # velocity, with the velocity as feed-forward, gave 0.80 m/s (docs/runner.md, "PX4")
    setpoint_form="position_velocity",
)
PX4_ROVER = AutopilotProfile(
    key="px4-rover",
    is_air=False,
    guided_mode="OFFBOARD",
    hold_mode="AUTO.LOITER",
    stream_before_guided=True,
    takeoff="none",
    setpoints_during_takeoff=True,
    prearm_prefixes=("Preflight Fail", "Arming denied", "Preflight"),
    speed_params=(("RO_SPEED_LIM", 1.0),),
    gcs_failsafe_params={"land": {"COM_OBL_RC_ACT": 5.0}, "rtl": {"COM_OBL_RC_ACT": 3.0}},
    slow_streams=(*_SLOW_COMMON, M.MAVLINK_MSG_ID_ODOMETRY),
    # PX4 rovers drive to an offboard position at their own cruise speed (the velocity is ignored), and
    # hold a velocity setpoint's speed only as well as their speed loop is tuned: the SIH ackermann rover
    # (RO_SPEED_P 0.001, feed-forward only) drove 1.3 m/s for 0.8 commanded. Velocity, trimmed.
    speed_trim=True,
    line_up=True,  # the SIH ackermann rover lost 3 s turning round at the start without it
)
PROFILES: dict[str, AutopilotProfile] = {
    p.key: p for p in (ARDUPILOT_COPTER, ARDUPILOT_ROVER, PX4_MULTICOPTER, PX4_ROVER)
}

_GROUND_TYPES = (M.MAV_TYPE_GROUND_ROVER, M.MAV_TYPE_SURFACE_BOAT)


class UnsupportedAutopilotError(ValueError):
    """A heartbeat from an autopilot or vehicle type the runner has no profile for."""


def profile_for(autopilot: int, mav_type: int) -> AutopilotProfile:
    """The profile of a vehicle from its heartbeat's ``autopilot`` and ``type`` fields."""
    ground = mav_type in _GROUND_TYPES
    if autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ARDUPILOT_ROVER if ground else ARDUPILOT_COPTER
    if autopilot == M.MAV_AUTOPILOT_PX4:
        return PX4_ROVER if ground else PX4_MULTICOPTER
    raise UnsupportedAutopilotError(
        f"autopilot type {autopilot} (MAV_AUTOPILOT) is not supported: accepted ArduPilot (3) and PX4 (12)"
    )
