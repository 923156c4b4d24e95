"""Modes: switching with each stack's entry conditions, and where a failsafe's action takes the vehicle.

A mode is a :class:`~sim.autopilot.flavour.ModeSpec` of the flavour; what it does is its
:class:`~sim.autopilot.flavour.Behaviour`. Entering a mode captures the hold point and recomputes the
reference handed to the model.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.flavour import Behaviour, FailsafeAction, ModeSpec, Outcome

if TYPE_CHECKING:
    from sim.autopilot.core import Autopilot


class ModeRules:
    """The mode rules of one :class:`~sim.autopilot.core.Autopilot` (whose state they read and change)."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.autopilot = autopilot

    def set_mode_custom(self, custom_mode: int) -> Outcome:
        """Switch to the mode whose heartbeat custom_mode is ``custom_mode``."""
        ap = self.autopilot
        spec = ap.flavour.mode_by_custom(custom_mode)
        if spec is None:
            return Outcome(
                mav.MAV_RESULT_UNSUPPORTED, f"Unknown mode {custom_mode}", mav.MAV_SEVERITY_WARNING
            )
        return self.set_mode(spec)

    def set_mode(self, spec: ModeSpec) -> Outcome:
        """Switch mode, applying each stack's entry conditions."""
        ap = self.autopilot
        fl = ap.flavour
        if spec is ap.mode:
            return Outcome(mav.MAV_RESULT_ACCEPTED)
        needs_pos = spec.behaviour in (Behaviour.GUIDED, Behaviour.HOLD, Behaviour.RTL, Behaviour.MISSION)
        if needs_pos and not ap.ready:
            return Outcome(mav.MAV_RESULT_FAILED, fl.text_mode_change_failed(spec.name, "requires position"))
        if spec.behaviour is Behaviour.MISSION and fl.mission_refused_when_armed and ap.armed:
            return Outcome(mav.MAV_RESULT_FAILED, fl.text_mode_change_failed(spec.name, "no mission"))
        if (
            spec.behaviour is Behaviour.GUIDED
            and fl.guided_needs_stream
            and not ap.guided.setpoints_streaming()
        ):
            return Outcome(
                mav.MAV_RESULT_DENIED,
                fl.text_mode_change_failed(spec.name, "no offboard signal (stream setpoints first, > 2 Hz)"),
                mav.MAV_SEVERITY_CRITICAL,
            )
        self.enter(spec)
        ap.failsafe = None  # the operator took over
        ap.geofence.pending = None  # (PX4: a mode change during a failsafe's hold is a takeover)
        return Outcome(mav.MAV_RESULT_ACCEPTED)

    def enter(self, spec: ModeSpec) -> None:
        """Enter ``spec`` (no entry conditions): the hold point captured, the mode's phase started."""
        ap = self.autopilot
        ap.mode = spec
        ap.rtl_phase = ""
        if spec.behaviour not in (Behaviour.GUIDED, Behaviour.TAKEOFF):
            ap.takeoff_z = None
            ap.liftoff_pending = False
        ap.capture_hold()
        b = spec.behaviour
        if b is Behaviour.GUIDED:
            if not ap.flavour.guided_needs_stream:
                ap.target = None  # ArduPilot GUIDED starts by holding position
            ap.target_timed_out = False
        elif b is Behaviour.RTL:
            ap.rtl_phase = "climb" if ap.kind == "quad" else "return"
        elif b is Behaviour.TAKEOFF and ap.armed and ap.landed:
            ap.flight.start_takeoff(ap.flavour.takeoff_alt_default_m(ap.params))
        ap.update_reference()

    def failsafe_to(self, action: FailsafeAction, why: str) -> None:
        """A failsafe's ``action``, explained by ``why``: warn, or switch to the mode that carries it out."""
        ap = self.autopilot
        ap.failsafe = why
        if action is FailsafeAction.NONE:
            return
        if action is FailsafeAction.WARN:
            ap.say(why, mav.MAV_SEVERITY_CRITICAL)
            return
        if action is FailsafeAction.TERMINATE:
            ap.say(f"{why}: flight termination", mav.MAV_SEVERITY_CRITICAL)
            ap.arming.disarm_now("Flight termination")
            return
        spec = self.failsafe_mode(action)
        ap.say(f"{why}: switching to {spec.name}", mav.MAV_SEVERITY_CRITICAL)
        if spec is not ap.mode:
            self.enter(spec)

    def failsafe_mode(self, action: FailsafeAction) -> ModeSpec:
        """The mode that carries out a HOLD, RTL or LAND action (a rover holds instead of landing)."""
        ap = self.autopilot
        behaviour = {
            FailsafeAction.HOLD: Behaviour.HOLD,
            FailsafeAction.RTL: Behaviour.RTL,
            FailsafeAction.LAND: Behaviour.LAND,
        }[action]
        if ap.kind == "rover" and behaviour is Behaviour.LAND:
            behaviour = Behaviour.HOLD
        if behaviour is Behaviour.HOLD:
            return ap.flavour.failsafe_hold_mode()
        return ap.flavour.mode_for_behaviour(behaviour)

    def failsafe_enter(self, action: FailsafeAction, why: str) -> None:
        """Carry out a failsafe's HOLD / RTL / LAND / TERMINATE in silence (the caller said the stack's words)."""
        ap = self.autopilot
        ap.failsafe = why
        if action is FailsafeAction.TERMINATE:
            ap.arming.disarm_now("Flight termination")
            return
        spec = self.failsafe_mode(action)
        if spec is not ap.mode:
            self.enter(spec)
