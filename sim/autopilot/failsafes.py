"""Failsafes: the lost setpoint stream, the lost ground station (GCS heartbeats), the geofence (fence.py).

:meth:`Failsafes.check` runs every armed tick; what a failsafe does is the flavour's
:class:`~sim.autopilot.flavour.FailsafeAction`, carried out by ``ModeRules.failsafe_to``. The parameters
it reads are derived once per parameter change (``Autopilot.failsafe_params``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.flavour import Behaviour, FailsafeAction
from sim.autopilot.targets import FailsafeParams
from sim.vehicle import Kinematics, VehicleState

if TYPE_CHECKING:
    from sim.autopilot.core import Autopilot


class Failsafes:
    """The failsafe checks of one :class:`~sim.autopilot.core.Autopilot` (whose state they read and change)."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.autopilot = autopilot

    def check(self, st: VehicleState | Kinematics) -> None:
        """The failsafe checks of an armed tick: the guided target's timeouts, the GCS heartbeats, the fence."""
        ap = self.autopilot
        t = ap.t_s
        cfg = ap.failsafe_params()
        if ap.mode.behaviour is Behaviour.GUIDED and ap.target is not None:
            expiry = ap.guided.target_expiry(t, cfg)
            if expiry == "setpoint_loss":
                ap.mode_rules.failsafe_to(cfg.setpoint_loss[1], "Failsafe: offboard signal lost")
            elif expiry == "guided_timeout":
                ap.target_timed_out = True
                ap.capture_hold()
                ap.update_reference()
        gcs_action = cfg.gcs_failsafe[2]
        gcs_lost = self.gcs_lost(t, cfg)
        if gcs_lost and not ap.gcs_failsafe_active:
            ap.gcs_failsafe_active = True  # once per loss, as ArduPilot does
            if ap.kind == "quad" and ap.landed:
                ap.say("GCS Failsafe", mav.MAV_SEVERITY_CRITICAL)
                ap.arming.disarm_now(ap.flavour.text_auto_disarm(False))
            else:
                ap.mode_rules.failsafe_to(gcs_action, "GCS Failsafe")
        elif not gcs_lost and ap.gcs_failsafe_active:
            ap.gcs_failsafe_active = False
            if ap.failsafe == "GCS Failsafe":
                ap.failsafe = None
            ap.say("GCS Failsafe Cleared")
        if ap.geofence.active(cfg.fence):
            ap.geofence.check(st, cfg.fence)

    def gcs_lost(self, t: float, cfg: FailsafeParams) -> bool:
        """Whether the GCS failsafe's condition holds at ``t`` (its heartbeats older than the timeout)."""
        ap = self.autopilot
        _gcs_id, gcs_timeout_s, gcs_action = cfg.gcs_failsafe
        return (
            gcs_action is not FailsafeAction.NONE
            and ap.gcs_last_s is not None
            and (t - ap.gcs_last_s > gcs_timeout_s)
        )

    def gcs_heartbeat(self, sysid: int) -> None:
        """A HEARTBEAT from a GCS with ``sysid`` arrived (GCS failsafe bookkeeping)."""
        ap = self.autopilot
        gcs_id, _, _ = ap.derived(ap.flavour.gcs_failsafe)
        if sysid == gcs_id:
            ap.gcs_last_s = ap.t_s

    def outside_fence(self, pos_ned_m: np.ndarray) -> bool:
        """Whether ``pos_ned_m`` (m, home NED) is outside an enforced fence (False when none is)."""
        ap = self.autopilot
        return bool(ap.geofence.breached_names(pos_ned_m, ap.failsafe_params().fence))
