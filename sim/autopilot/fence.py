"""The geofence: the uploaded fence items, the circle about home and the ceiling, checked as each stack does.

What is fenced (:meth:`Geofence.breached_names`, in ArduPilot's names): the ceiling ("Max Alt", FENCE_ALT_MAX
/ GF_MAX_VER_DIST above home), the circle about home ("Circle", FENCE_RADIUS / GF_MAX_HOR_DIST) and the
uploaded inclusion / exclusion circles ("Polygon": ArduPilot enables them with FENCE_TYPE bit 2; several
inclusion circles are intersected). PX4 drops uploaded circles that do not contain home, with its words.

A new breach (:meth:`Geofence.check`, at the stack's rate: ArduCopter 25 Hz, Rover 10 Hz, PX4 5 Hz, armed
only) says the stack's words (``Flavour.text_fence_breached``) and takes its action: ArduPilot at once
(further than 100 m out: land / hold), saying "Manual recovery started" with the mode change; PX4 holds
first for COM_FAIL_ACT_T before a return or a landing ("Failsafe activated: entering Hold for 5 seconds"),
and a mode change by a client in that window is a takeover that ends the failsafe. Back inside, ArduCopter
says "Fence breach cleared". ArduPilot's avoidance (:meth:`Geofence.avoid`, AVOID_ENABLE bit 0) limits a
guided velocity target so that the vehicle stops FENCE_MARGIN inside the fence, and says so in FENCE_STATUS.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.flavour import Behaviour, FailsafeAction, FenceConfig
from sim.vehicle import Kinematics, MotionRef, VehicleState

if TYPE_CHECKING:
    from sim.autopilot.core import Autopilot

AVOID_DECEL_MPS2 = 1.0  # avoidance: the outward speed allowed at distance d is sqrt(2 a d)
# Folding (lockstep): the largest acceleration either vehicle kind reaches (4 g, as core.py's fall bound), so
# that a vehicle at speed v is within (v + a h) h of where it is after h seconds.
REACH_ACCEL_MPS2 = 40.0
CIRCLES = (mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)
FENCE_COMMANDS = (
    *CIRCLES,
    mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    mav.MAV_CMD_NAV_FENCE_RETURN_POINT,
)


@dataclass(frozen=True, slots=True)
class FenceItem:
    """One uploaded fence item as the vehicle keeps it (MISSION_ITEM_INT fields)."""

    command: int
    frame: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float


@dataclass(frozen=True, slots=True)
class Circle:
    """A fence circle in home NED: centre (m), radius (m), whether the vehicle must stay inside."""

    north_m: float
    east_m: float
    radius_m: float
    inclusion: bool


class Geofence:
    """The geofence of one :class:`~sim.autopilot.core.Autopilot` (module docstring)."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.autopilot = autopilot
        self.items: list[FenceItem] = []
        self.circles: tuple[Circle, ...] = ()  # the enforced circles (PX4: none if one misses home)
        self.breach_count = 0
        self.breach_type = mav.FENCE_BREACH_NONE
        self.breach_time_ms = 0
        self.mitigating = False  # avoidance is limiting the vehicle now (FENCE_STATUS VEL_LIMIT)
        self.pending: tuple[FailsafeAction, float] | None = None  # PX4: the action after its hold, and when
        self.next_check_s = 0.0

    # -- the items ----------------------------------------------------------------------------------------
    def set_items(
        self, items: list[FenceItem], to_ned: Callable[[float, float], tuple[float, float]]
    ) -> None:
        """Keep uploaded items; their circles in home NED by ``to_ned(lat, lon) -> (n, e)``."""
        ap = self.autopilot
        self.items = list(items)
        circles = []
        for it in items:
            if it.command in CIRCLES:
                n, e = to_ned(it.x * 1e-7, it.y * 1e-7)
                circles.append(Circle(n, e, it.param1, it.command == mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION))
        self.circles = tuple(circles)
        if ap.flavour.fence_needs_home_inside and any(self._outside_circle(c, 0.0, 0.0) for c in circles):
            # PX4 geofence.cpp: a fence that does not contain home is dropped, and said so
            ap.say("Geofence invalid, doesn't contain Home position\t", mav.MAV_SEVERITY_CRITICAL)
            self.circles = ()
        ap.params.version += 1  # what is derived from the fence (FailsafeParams, folding) is derived again

    def has_items(self, cfg: FenceConfig) -> bool:
        """Uploaded circles are enforced now."""
        return cfg.items and bool(self.circles)

    def active(self, cfg: FenceConfig) -> bool:
        """Anything is fenced: the circle about home or the ceiling, or enforced items."""
        return cfg.enabled or self.has_items(cfg)

    # -- where the vehicle is -------------------------------------------------------------------------------
    @staticmethod
    def _outside_circle(c: Circle, north_m: float, east_m: float) -> bool:
        inside = math.hypot(north_m - c.north_m, east_m - c.east_m) <= c.radius_m
        return not inside if c.inclusion else inside

    def breached_names(self, pos_ned_m: np.ndarray, cfg: FenceConfig) -> list[str]:
        """The fences ``pos_ned_m`` (m, home NED) is outside of, in ArduPilot's names and order."""
        names = []
        n, e = float(pos_ned_m[0]), float(pos_ned_m[1])
        if cfg.enabled and cfg.alt_max_m > 0 and -float(pos_ned_m[2]) > cfg.alt_max_m:
            names.append("Max Alt")
        if cfg.enabled and cfg.radius_m > 0 and math.hypot(n, e) > cfg.radius_m:
            names.append("Circle")
        if self.has_items(cfg) and any(self._outside_circle(c, n, e) for c in self.circles):
            names.append("Polygon")
        return names

    def outside_m(self, pos_ned_m: np.ndarray, cfg: FenceConfig) -> float:
        """How far outside the nearest enforced boundary it is (<= 0: inside all)."""
        n, e = float(pos_ned_m[0]), float(pos_ned_m[1])
        out = [
            math.hypot(n - c.north_m, e - c.east_m) - c.radius_m for c in self.boundaries(cfg) if c.inclusion
        ]
        return max(out, default=-math.inf)

    def boundaries(self, cfg: FenceConfig) -> list[Circle]:
        """Every enforced boundary circle: the uploaded ones, then the circle about home (an inclusion)."""
        circles = list(self.circles) if self.has_items(cfg) else []
        if cfg.enabled and cfg.radius_m > 0:
            circles.append(Circle(0.0, 0.0, cfg.radius_m, True))
        return circles

    # -- the tick -----------------------------------------------------------------------------------------
    def check(self, st: VehicleState | Kinematics, cfg: FenceConfig) -> None:
        """An armed tick: the PX4 hold's end, avoidance, and at the stack's rate the breach check."""
        ap = self.autopilot
        if self.pending is not None and ap.t_s + 1e-9 >= self.pending[1]:
            action, self.pending = self.pending[0], None
            ap.say("Failsafe activated\t", mav.MAV_SEVERITY_CRITICAL)
            ap.mode_rules.failsafe_enter(action, "Geofence")
        if cfg.avoid:
            self.avoid(st, cfg)
        if ap.t_s + 1e-9 < self.next_check_s:
            return
        self.next_check_s = ap.t_s + ap.flavour.fence_check_period_s
        if ap.kind == "quad" and ap.landed:
            return
        names = self.breached_names(st.pos_ned_m, cfg)
        if names and not ap.fence_breached:
            self._breach(names, st, cfg)
        elif not names and ap.fence_breached:
            ap.fence_breached = False
            if ap.failsafe is not None and "ence" in ap.failsafe:
                ap.failsafe = None
            if ap.flavour.text_fence_cleared:
                ap.say(ap.flavour.text_fence_cleared, mav.MAV_SEVERITY_NOTICE)

    def _breach(self, names: list[str], st: VehicleState | Kinematics, cfg: FenceConfig) -> None:
        ap = self.autopilot
        fl = ap.flavour
        ap.fence_breached = True
        self.breach_count += 1
        self.breach_type = mav.FENCE_BREACH_MAXALT if names == ["Max Alt"] else mav.FENCE_BREACH_BOUNDARY
        self.breach_time_ms = round(ap.t_s * 1000.0)
        if fl.reports_fence_status:
            ap.announce.append(mav.MAVLINK_MSG_ID_FENCE_STATUS)  # sent at once (AC_Fence.cpp)
        for severity, text in fl.text_fence_breached(names):
            ap.say(text, severity)
        action = cfg.action
        why = f"Geofence: {', '.join(names)}"
        if action in (FailsafeAction.NONE, FailsafeAction.WARN):
            ap.failsafe = why
            return
        if self.outside_m(st.pos_ned_m, cfg) > fl.fence_give_up_m:
            action = FailsafeAction.LAND if ap.kind == "quad" else FailsafeAction.HOLD
        if cfg.delay_s > 0 and action in (FailsafeAction.RTL, FailsafeAction.LAND):
            # PX4 failsafe framework: hold first; a mode change meanwhile is the user taking over
            ap.say(
                f"Failsafe activated: entering Hold for {cfg.delay_s:g} seconds\t", mav.MAV_SEVERITY_CRITICAL
            )
            ap.mode_rules.failsafe_enter(FailsafeAction.HOLD, why)
            self.pending = (action, ap.t_s + cfg.delay_s)
            return
        if cfg.delay_s > 0:
            ap.say("Failsafe activated\t", mav.MAV_SEVERITY_CRITICAL)
        ap.mode_rules.failsafe_enter(action, why)
        if fl.fence_recovery_text:
            ap.say(fl.fence_recovery_text)

    def quiet_until_s(self, st: VehicleState | Kinematics, cfg: FenceConfig, horizon_s: float) -> float:
        """Until when (sim time) this tick's fence logic would do nothing, for the lockstep folding.

        -inf when avoidance may act within ``horizon_s``; else the end of a PX4 hold, or the next check
        unless that check and every one after it within ``horizon_s`` provably finds nothing to do (no
        breach within reach, none to clear): then +inf, the caller folding no further than ``horizon_s``, and
        the checks it folded are kept on schedule by :meth:`skip_checks`.
        """
        if cfg.avoid and not self._avoidance_idle(st, cfg, horizon_s):
            return -math.inf
        if self.pending is not None:
            return min(self.next_check_s, self.pending[1])
        if self.autopilot.fence_breached or not self._inside_within(st, cfg, horizon_s):
            return self.next_check_s
        return math.inf

    def skip_checks(self, ticks: range) -> None:
        """The checks of folded ``ticks`` (tick indices) that found nothing: only their schedule, as ticked."""
        ap = self.autopilot
        period = ap.flavour.fence_check_period_s
        for i in ticks:
            t = i * ap.tick_s  # as t_s reads at that tick
            if t + 1e-9 >= self.next_check_s:
                self.next_check_s = t + period

    def _inside_within(self, st: VehicleState | Kinematics, cfg: FenceConfig, horizon_s: float) -> bool:
        """Every point the vehicle can reach within ``horizon_s`` is inside every fence (a bound, as avoidance's)."""
        v = st.vel_ned_mps
        reach = (math.hypot(float(v[0]), float(v[1]), float(v[2])) + REACH_ACCEL_MPS2 * horizon_s) * horizon_s
        n, e, d = float(st.pos_ned_m[0]), float(st.pos_ned_m[1]), float(st.pos_ned_m[2])
        if cfg.enabled and cfg.alt_max_m > 0 and -d + reach >= cfg.alt_max_m:
            return False
        for c in self.boundaries(cfg):
            r = math.hypot(n - c.north_m, e - c.east_m)
            if (r + reach >= c.radius_m) if c.inclusion else (r - reach <= c.radius_m):
                return False
        return True

    def _avoidance_idle(self, st: VehicleState | Kinematics, cfg: FenceConfig, horizon_s: float) -> bool:
        """Avoidance would not limit the target within ``horizon_s`` (a bound: at most REACH_ACCEL_MPS2)."""
        ap = self.autopilot
        if self.mitigating:
            return False
        target = ap.target
        if target is None or target.has_pos or target.ref.vel_ned_mps is None:
            return True
        circles = [c for c in self.boundaries(cfg) if c.inclusion]
        n, e = float(st.pos_ned_m[0]), float(st.pos_ned_m[1])
        v = st.vel_ned_mps
        travel = (math.hypot(float(v[0]), float(v[1])) + REACH_ACCEL_MPS2 * horizon_s) * horizon_s
        tv = target.ref.vel_ned_mps
        speed = math.hypot(float(tv[0]), float(tv[1]))
        for c in circles:
            room = c.radius_m - cfg.margin_m - math.hypot(n - c.north_m, e - c.east_m) - travel
            if room <= 0 or 2.0 * AVOID_DECEL_MPS2 * room <= speed * speed:
                return False
        return True

    def avoid(self, st: VehicleState | Kinematics, cfg: FenceConfig) -> None:
        """ArduPilot AC_Avoid: a guided velocity target's outward speed limited to stop ``margin_m`` inside."""
        ap = self.autopilot
        target = ap.target
        if (
            ap.mode.behaviour is not Behaviour.GUIDED
            or target is None
            or target.has_pos
            or ap.target_timed_out
            or target.ref.vel_ned_mps is None
            or ap.takeoff_z is not None
        ):
            self._stop_mitigating()
            return
        limited = self.limited_velocity(st.pos_ned_m, target.ref.vel_ned_mps, cfg)
        if limited is None:
            self._stop_mitigating()
            return
        self.mitigating = True
        ref = target.ref
        ap.set_reference(MotionRef(None, limited, ref.acc_ned_mps2, ref.yaw_rad, ref.yaw_rate_radps))

    def _stop_mitigating(self) -> None:
        if self.mitigating:
            self.mitigating = False
            self.autopilot.update_reference()

    def limited_velocity(
        self, pos_ned_m: np.ndarray, vel_ned_mps: np.ndarray, cfg: FenceConfig
    ) -> np.ndarray | None:
        """The velocity with its outward part towards each inclusion boundary limited (None: no limit)."""
        vel = np.array(vel_ned_mps, dtype=np.float64)
        changed = False
        for c in self.boundaries(cfg):
            if not c.inclusion:
                continue
            off = np.array([float(pos_ned_m[0]) - c.north_m, float(pos_ned_m[1]) - c.east_m])
            r = float(np.hypot(off[0], off[1]))
            if r < 1e-6:
                continue
            u = off / r
            outward = float(vel[0] * u[0] + vel[1] * u[1])
            room = c.radius_m - cfg.margin_m - r
            allowed = math.sqrt(2.0 * AVOID_DECEL_MPS2 * room) if room > 0 else 0.0
            if outward > allowed + 1e-9:
                vel[:2] -= (outward - allowed) * u
                changed = True
        return vel if changed else None
