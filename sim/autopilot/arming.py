"""Arming: the pre-arm checks, arm and disarm, and ArduPilot's repeated pre-arm report.

The checks are the simulated estimator (``ready``), an armable mode and the fence (inside it); ArduPilot's
ARMING_CHECK=0 skips them, as does the force magic. Disarming in the air needs force. Each refusal is the
stack's own result (FAILED on ArduPilot, DENIED on PX4) and words.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.flavour import Behaviour, Outcome
from sim.autopilot.targets import GROUND_IDLE

if TYPE_CHECKING:
    from sim.autopilot.core import Autopilot


class ArmingRules:
    """The arming rules of one :class:`~sim.autopilot.core.Autopilot` (whose state they read and change)."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.autopilot = autopilot

    def prearm_reason(self) -> str | None:
        """Why the pre-arm checks fail now (None: they pass), in the stack's words (without its prefix)."""
        ap = self.autopilot
        if "ARMING_CHECK" in ap.params and ap.params.get("ARMING_CHECK") == 0:
            return None
        fl = ap.flavour
        if not ap.ready:
            return fl.text_ekf_not_ready
        if not ap.gps_fix():
            return fl.text_gps_prearm()
        battery = fl.battery(ap.params, ap.battery_failed, 4 if ap.kind == "quad" else 3)[2]
        if battery is not None:
            return battery
        if not ap.mode.can_arm:
            return f"Mode {ap.mode.name} not armable"
        names = ap.geofence.breached_names(ap.state.pos_ned_m, ap.failsafe_params().fence)
        if names:
            return f"Vehicle breaching {names[-1]} fence"
        return None

    def run_prearm_checks(self) -> Outcome:
        """MAV_CMD_RUN_PREARM_CHECKS: report a failing check now (refused while armed, as on both stacks)."""
        ap = self.autopilot
        if ap.armed:
            return Outcome(mav.MAV_RESULT_TEMPORARILY_REJECTED)
        reason = self.prearm_reason()
        if reason is not None:
            ap.say(ap.flavour.text_prearm(reason), mav.MAV_SEVERITY_CRITICAL)
            ap.last_prearm_report_s = ap.t_s
        return Outcome(mav.MAV_RESULT_ACCEPTED)

    def arm(self, force: bool = False) -> Outcome:
        """MAV_CMD_COMPONENT_ARM_DISARM param1=1 with pre-arm checks (``force`` skips them)."""
        ap = self.autopilot
        if ap.armed:
            return Outcome(mav.MAV_RESULT_ACCEPTED)
        fl = ap.flavour
        if not force:
            reason = self.prearm_reason()
            if reason is not None:
                return Outcome(fl.arm_denied_result, fl.text_prearm(reason), mav.MAV_SEVERITY_CRITICAL)
        ap.armed = True
        ap.model.set_armed(True)
        ap._state = None
        ap.landed_since_s = ap.t_s
        ap.flown_since_arm = False
        ap.failsafe = None
        ap.capture_hold()
        if ap.mode.behaviour is Behaviour.TAKEOFF and ap.kind == "quad":
            alt_m = ap.pending_takeoff_alt_m or ap.flavour.takeoff_alt_default_m(ap.params)
            ap.pending_takeoff_alt_m = None
            ap.flight.start_takeoff(alt_m)
        ap.update_reference()
        ap.say(fl.text_armed)
        return Outcome(mav.MAV_RESULT_ACCEPTED)

    def disarm(self, force: bool = False, reason: str = "") -> Outcome:
        """Disarm; in the air only with ``force`` (as both stacks require)."""
        ap = self.autopilot
        if not ap.armed:
            return Outcome(mav.MAV_RESULT_ACCEPTED)
        if ap.kind == "quad" and not ap.landed and not force:
            fl = ap.flavour
            return Outcome(fl.arm_denied_result, fl.text_disarm_in_air, mav.MAV_SEVERITY_WARNING)
        self.disarm_now(reason or ap.flavour.text_disarmed())
        return Outcome(mav.MAV_RESULT_ACCEPTED)

    def disarm_now(self, text: str) -> None:
        """Disarm now (no checks), saying ``text``: the motors stop, a multicopter counts as landed."""
        ap = self.autopilot
        ap.armed = False
        ap.model.set_armed(False)
        ap._state = None
        ap.takeoff_z = None
        ap.liftoff_pending = False
        ap.rtl_phase = ""
        if ap.kind == "quad":
            ap.landed = True
        ap.say(text)
        ap.set_reference(GROUND_IDLE)

    def report_prearm(self) -> None:
        """ArduPilot repeats a failing pre-arm check every PREARM_REPORT_PERIOD_S while disarmed."""
        ap = self.autopilot
        if ap.t_s - ap.last_prearm_report_s < ap.flavour.prearm_report_period_s:
            return
        reason = self.prearm_reason() if not ap.ready else None
        if reason is not None:
            ap.say(ap.flavour.text_prearm(reason), mav.MAV_SEVERITY_CRITICAL)
            ap.last_prearm_report_s = ap.t_s
