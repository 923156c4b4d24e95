"""What differs between autopilot flavours, behind one small interface the core uses.

A flavour (``ardupilot.py``, ``px4.py``) supplies mode numbering, which modes arm, the parameter table with
the stack's own names, and a few semantic choices (how NAV_TAKEOFF works, what a setpoint-loss or fence
breach does). The core (``core.py``) implements the behaviours once.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.params import ParamSpec, ParamTable


def param_int(value: float, default: int = 0) -> int:
    """A float command parameter as an int; NaN / infinite / huge values give ``default``."""
    if not math.isfinite(value) or abs(value) > 2**31:
        return default
    return round(value)


class Behaviour(enum.Enum):
    """The flavour-independent behaviour a mode selects."""

    MANUAL = "manual"  # pilot modes; with no RC input the sim holds position (or stays on the ground)
    HOLD = "hold"  # LOITER / BRAKE / HOLD: hold the position where the mode was entered
    GUIDED = "guided"  # GUIDED / OFFBOARD: follow external setpoints
    TAKEOFF = "takeoff"  # PX4 AUTO.TAKEOFF: climb to the takeoff altitude, then hold
    LAND = "land"  # descend, touch down, disarm
    RTL = "rtl"  # climb, return home, land (rover: drive home, hold)
    MISSION = "mission"  # AUTO with the (always empty) mission: hold


class FailsafeAction(enum.Enum):
    """What a failsafe (setpoint loss, fence breach, GCS loss) does."""

    NONE = "none"
    WARN = "warn"
    HOLD = "hold"
    RTL = "rtl"
    LAND = "land"
    TERMINATE = "terminate"  # flight termination: disarm where it is (ArduPilot Rover FENCE_ACTION 5, PX4 4)


@dataclass(frozen=True, slots=True)
class ModeSpec:
    """One flight mode: its name, heartbeat custom_mode, behaviour and whether it can arm."""

    name: str
    custom_mode: int
    behaviour: Behaviour
    can_arm: bool
    base_flags: int = 0


@dataclass(frozen=True, slots=True)
class Outcome:
    """Result of a command: a MAV_RESULT and an optional STATUSTEXT explaining it."""

    result: int
    text: str | None = None
    severity: int = mav.MAV_SEVERITY_INFO


@dataclass(frozen=True, slots=True)
class FenceConfig:
    """The geofence: a circle about home and a ceiling (0 = off), the uploaded items, the breach action.

    ``enabled``: the parameter fence (radius about home, ceiling) is on; ``items``: uploaded fence items are
    enforced when there are any (ArduPilot FENCE_ENABLE with FENCE_TYPE bit 2; PX4 whenever GF_ACTION is not
    0). ``delay_s``: PX4 holds this long (COM_FAIL_ACT_T) before an RTL or LAND action; ``margin_m`` and
    ``avoid``: ArduPilot's AC_Avoid stops velocity targets ``margin_m`` inside (AVOID_ENABLE bit 0).
    """

    enabled: bool
    radius_m: float
    alt_max_m: float
    action: FailsafeAction
    items: bool = False
    delay_s: float = 0.0
    margin_m: float = 0.0
    avoid: bool = False


class Flavour:
    """Base of the ArduPilot and PX4 flavours. Subclasses fill in the tables and hooks."""

    name: str = "base"
    mav_autopilot: int = 0
    arm_denied_result: int = mav.MAV_RESULT_FAILED
    sysid_param: str = ""
    #: NAV_TAKEOFF semantics: ArduPilot only in GUIDED (stays in GUIDED); PX4 switches to AUTO.TAKEOFF.
    takeoff_switches_mode: bool = False
    #: PX4 OFFBOARD takes off from the ground on a position setpoint; ArduPilot GUIDED needs NAV_TAKEOFF.
    setpoint_takes_off: bool = False
    #: PX4 needs setpoints already streaming before OFFBOARD can be entered.
    guided_needs_stream: bool = False
    #: NAV_TAKEOFF param7: ArduPilot = altitude above home; PX4 = AMSL altitude.
    takeoff_alt_is_amsl: bool = False
    #: ArduCopter: seconds of motor spool-up after NAV_TAKEOFF before the climb (MOT_SPOOL_TIME); until the
    #: copter has left the ground it counts as landed and a position target cancels the takeoff. 0: none.
    takeoff_spool_s: float = 0.0
    #: ArduPilot refuses AUTO while armed (its mission is always empty); PX4 holds in AUTO.MISSION.
    mission_refused_when_armed: bool = False
    #: ArduPilot drops a position target outside an enabled fence; PX4 flies it and breaches.
    fence_drops_position_targets: bool = False
    #: DO_REPOSITION: ArduPilot flies there in GUIDED; PX4 holds there in AUTO.LOITER.
    reposition_in_guided: bool = False
    #: PX4 disarms COM_DISARM_LAND after any landing; ArduPilot its landing delay only after LAND / RTL.
    disarm_after_any_landing: bool = False
    #: ArduPilot repeats a failing pre-arm check's text this often while disarmed (inf: never).
    prearm_report_period_s: float = math.inf
    #: the parameter MAV_CMD_DO_FENCE_ENABLE sets (None: the command is unsupported).
    fence_enable_param: str | None = None
    #: the command id SET_MODE is acknowledged with (ArduPilot: the message id 11; PX4: DO_SET_MODE).
    set_mode_ack_command: int = mav.MAV_CMD_DO_SET_MODE
    #: PX4 sends INT32 parameters bytewise (the int's bytes in the float field); ArduPilot casts them.
    int_params_bytewise: bool = False
    #: EKF_STATUS_REPORT, ArduPilot's own estimator summary (PX4 has no such message).
    reports_ekf_status: bool = False
    #: streams this stack adds to the common defaults (``protocol.DEFAULT_RATES_HZ``), and lacks
    extra_stream_rates_hz: Mapping[int, float] = MappingProxyType({})
    absent_streams: tuple[int, ...] = ()
    #: AUTOPILOT_VERSION: the release emulated, and the uid bit that tells the flavours apart
    firmware_version: tuple[int, int, int] = (0, 0, 0)
    uid_flavour_bit: int = 0
    #: the geofence: how often it is checked (ArduCopter 25 Hz, Rover 10 Hz, PX4 5 Hz), whether FENCE_STATUS
    #: and the SYS_STATUS geofence bit exist (ArduPilot), the mode change's words (ArduPilot "Manual recovery
    #: started"), the distance beyond which ArduPilot lands / holds instead of its action
    fence_check_period_s: float = 0.01
    reports_fence_status: bool = False
    fence_recovery_text: str = ""
    fence_give_up_m: float = math.inf
    #: fence items must contain home, else the stack drops them (PX4, with its words)
    fence_needs_home_inside: bool = False
    #: the mission protocol: which request asks for an item (ArduPilot MISSION_REQUEST, PX4 _INT), the
    #: result for an upload while another peer's runs, the frame an item is read back in ("zero": ArduPilot's
    #: 0, "int": PX4's _INT variant of the uploaded one), whether seq 0 reads back ``current`` 1 (PX4)
    mission_request_id: int = mav.MAVLINK_MSG_ID_MISSION_REQUEST_INT
    mission_busy_result: int = mav.MAV_MISSION_ERROR
    mission_frame_back: str = "int"
    mission_current_first: bool = False
    #: ArduPilot answers an out-of-order item with INVALID_SEQUENCE (and goes on) and says why an upload
    #: failed ("Only 64 items are supported", "Non-positive circle radius"); PX4 ignores / only ACKs
    mission_says_errors: bool = False
    #: PX4 clears every type on MISSION_CLEAR_ALL of MAV_MISSION_TYPE_ALL; ArduPilot refuses it
    mission_clears_all_types: bool = False
    #: PX4: MAV_CMD_INJECT_FAILURE (with SYS_FAILURE_EN); ArduPilot: UNSUPPORTED
    failure_injection: bool = False
    #: PX4: a REAL32 PARAM_SET of an INT32 parameter is refused without an answer ("param types mismatch")
    strict_param_types: bool = False
    #: PX4: STATUSTEXT goes only to links that sent a GCS heartbeat within this (s); inf: to every link
    statustext_gcs_window_s: float = math.inf
    #: PX4 splits a text over 50 characters into chunks (``id``, ``chunk_seq``); ArduPilot truncates it
    statustext_chunks: bool = False
    #: the stack's words: the estimator not ready (pre-arm), armed, a refused disarm in the air, landed,
    #: back inside the fence
    text_ekf_not_ready: str = ""
    text_armed: str = ""
    text_disarm_in_air: str = ""
    text_landed: str = ""
    text_fence_cleared: str = ""

    def __init__(self, kind: str):
        if kind not in ("quad", "rover"):
            raise ValueError(f"unknown vehicle kind {kind!r}")
        self.kind = kind
        self.modes: list[ModeSpec] = self._modes()
        self._by_custom = {m.custom_mode: m for m in self.modes}
        self._by_name = {m.name: m for m in self.modes}

    # -- tables -----------------------------------------------------------------------------------------
    def _modes(self) -> list[ModeSpec]:
        raise NotImplementedError

    def param_specs(self) -> list[ParamSpec]:
        """The parameter table of this flavour and vehicle kind."""
        raise NotImplementedError

    @property
    def initial_mode(self) -> ModeSpec:
        """The mode at boot."""
        raise NotImplementedError

    def mode_by_custom(self, custom_mode: int) -> ModeSpec | None:
        """The mode with heartbeat ``custom_mode``, or None."""
        return self._by_custom.get(int(custom_mode))

    def mode_by_name(self, name: str) -> ModeSpec:
        """The mode called ``name`` (e.g. ``"GUIDED"``); KeyError if none."""
        return self._by_name[name]

    def mode_for_behaviour(self, behaviour: Behaviour) -> ModeSpec:
        """The first mode implementing ``behaviour`` (used by failsafes)."""
        for m in self.modes:
            if m.behaviour is behaviour:
                return m
        raise KeyError(behaviour)

    def decode_do_set_mode(self, param1: float, param2: float, param3: float) -> int | None:
        """custom_mode from MAV_CMD_DO_SET_MODE params, or None if not a custom-mode request."""
        raise NotImplementedError

    def failsafe_hold_mode(self) -> ModeSpec:
        """The mode a HOLD failsafe action selects (e.g. Copter BRAKE, Rover HOLD, PX4 AUTO.LOITER)."""
        return self.mode_for_behaviour(Behaviour.HOLD)

    # -- semantics --------------------------------------------------------------------------------------
    def guided_timeout_s(self, params: ParamTable) -> float:
        """Age after which velocity/acceleration-only targets stop being followed (inf = never)."""
        raise NotImplementedError

    def setpoint_loss(self, params: ParamTable) -> tuple[float, FailsafeAction]:
        """(timeout, action) when the setpoint stream stops in the guided mode (inf = no failsafe)."""
        raise NotImplementedError

    def fence(self, params: ParamTable) -> FenceConfig:
        """The current geofence configuration."""
        raise NotImplementedError

    def gcs_failsafe(self, params: ParamTable) -> tuple[int, float, FailsafeAction]:
        """(gcs sysid, timeout, action) of the GCS-heartbeat failsafe (NONE action when off)."""
        return 0, float("inf"), FailsafeAction.NONE

    def takeoff_alt_default_m(self, params: ParamTable) -> float:
        """Takeoff altitude above home when NAV_TAKEOFF gives none."""
        raise NotImplementedError

    def gps(self, params: ParamTable) -> tuple[bool, int, float]:
        """The simulated GPS by the stack's SIM_* parameters: (a 3D fix, satellites, HDOP)."""
        return True, 14, 0.7

    def battery(
        self, params: ParamTable, failed: bool, cells: int
    ) -> tuple[float | None, int | None, str | None]:
        """The battery as the stack's knobs make it.

        (The reported V, or None for the model's; the remaining %, or None; the pre-arm failure it causes, or
        None.)
        """
        return None, None, None

    def text_gps_prearm(self) -> str:
        """The pre-arm failure without a GPS fix."""
        return "GPS: no 3D fix"

    def land_speed_mps(self, params: ParamTable, alt_m: float) -> float:
        """Descent speed while landing at ``alt_m`` above home."""
        raise NotImplementedError

    def rtl_alt_m(self, params: ParamTable) -> float:
        """Return altitude above home."""
        raise NotImplementedError

    def disarm_delays_s(self, params: ParamTable) -> tuple[float, float]:
        """(armed-on-ground-without-takeoff delay, delay after landing) before auto-disarm."""
        raise NotImplementedError

    # -- texts ------------------------------------------------------------------------------------------
    def text_prearm(self, reason: str) -> str:
        """STATUSTEXT for a refused arming."""
        raise NotImplementedError

    def text_mode_change_failed(self, name: str, reason: str) -> str:
        """STATUSTEXT for a refused mode change."""
        raise NotImplementedError

    def text_disarmed(self) -> str:
        """STATUSTEXT when disarmed by command."""
        raise NotImplementedError

    def text_auto_disarm(self, after_landing: bool) -> str:
        """STATUSTEXT of an automatic disarm (after landing, or armed on the ground without taking off)."""
        raise NotImplementedError

    def text_fence_breached(self, names: list[str]) -> list[tuple[int, str]]:
        """The STATUSTEXTs (severity, text) of a new breach of the fences ``names``.

        "Max Alt", "Circle", "Polygon": the ceiling, the circle about home, the uploaded items.
        """
        raise NotImplementedError

    def speed_param(self) -> tuple[str, float]:
        """The parameter MAV_CMD_DO_CHANGE_SPEED sets, and its unit per m/s."""
        raise NotImplementedError

    def message_interval_refusal(self, msg_id: int) -> Outcome:
        """The answer to SET_MESSAGE_INTERVAL for a message this stack does not stream."""
        return Outcome(mav.MAV_RESULT_UNSUPPORTED)
