"""The flavour-independent autopilot: its state, the reference it hands the model, and the tick.

:class:`Autopilot` owns a :class:`sim.vehicle.VehicleModel` and advances it in fixed autopilot ticks
(``tick_s``, 10 ms by default): each tick it runs its logic at the current sim time, hands the model a
:class:`~sim.vehicle.MotionRef` when the reference changes, then steps the model by one tick. It has no
sockets and reads no clock: sim time is ``tick_index * tick_s``.

Its behaviour is in rooms, one module and class each, that read and change the state kept here:
``arming.py`` (pre-arm checks, arm, disarm), ``modes.py`` (mode changes, failsafe actions), ``flight.py``
(takeoff, land, return to launch, the land detector), ``guided.py`` (position targets, reposition, target
timeouts), ``failsafes.py`` (setpoint loss, GCS loss, the geofence). MAVLink lives in ``protocol.py`` and
its rooms; numbering and semantics per stack in the flavour.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.arming import ArmingRules
from sim.autopilot.failsafes import Failsafes
from sim.autopilot.fence import Geofence
from sim.autopilot.flavour import (
    Behaviour,
    Flavour,
    ModeSpec,
    Outcome,
)
from sim.autopilot.flight import FlightPhases
from sim.autopilot.guided import GuidedTargets
from sim.autopilot.modes import ModeRules
from sim.autopilot.params import ParamError, ParamTable
from sim.autopilot.targets import GROUND_IDLE, FailsafeParams, GuidedTarget
from sim.rotation import yaw_of_quat_wxyz
from sim.vehicle import Kinematics, MotionRef, VehicleModel, VehicleState

_T = TypeVar("_T")


# Folding quiet ticks (lockstep, ``Autopilot.step``): a multicopter cannot reach the ground within the folded
# ticks if it is higher than it could fall in that time at this downward acceleration (gravity plus drag in
# the worst wind, 4 g: thrust never points down at the tilts the controller allows), plus a margin.
FOLD_MAX_DOWN_ACCEL_MPS2 = 40.0
FOLD_GROUND_MARGIN_M = 0.1


class Autopilot:
    """One simulated autopilot instance driving one vehicle model (its rooms: the module docstring)."""

    def __init__(
        self,
        flavour: Flavour,
        model: VehicleModel,
        *,
        tick_s: float = 0.01,
        ready_after_s: float = 1.0,
    ):
        if flavour.kind != model.kind:
            raise ValueError(f"flavour is for {flavour.kind!r} but the model is a {model.kind!r}")
        self.flavour = flavour
        self.model = model
        self.kind = model.kind
        self.tick_s = float(tick_s)
        self.ready_after_s = float(ready_after_s)
        self.params = ParamTable(flavour.param_specs())
        self.tick_index = 0
        self.statustexts: list[tuple[int, str]] = []  # (severity, text) queued for the next emit
        self.statustext_id = 0  # the id of the last chunked STATUSTEXT (PX4)
        self.failsafe: str | None = None  # the failsafe in force, in words (None: none)
        # modes (modes.py) and arming (arming.py)
        self.mode: ModeSpec = flavour.initial_mode
        self.armed = False
        self.landed = True
        self.last_prearm_report_s = 0.0  # as ArduPilot: the first report comes 30 s after boot
        self.was_ready = False  # the estimator's readiness announced (home and origin sent)
        # where the vehicle holds, and the reference handed to the model (here)
        self.hold_pos = np.zeros(3)
        self.hold_yaw = 0.0
        self.reference: MotionRef = GROUND_IDLE  # what the autopilot wants the model to track now
        self.last_ref: MotionRef = GROUND_IDLE  # what the model was last handed
        # flight phases (flight.py): takeoff, landing, return to launch
        self.takeoff_z: float | None = None  # the climb's target, NED z (None: no climb)
        self.pending_takeoff_alt_m: float | None = None  # PX4: NAV_TAKEOFF while disarmed, climbs on arming
        # ArduCopter: after NAV_TAKEOFF the copter stays "landed" (land_complete) while its motors spool up
        # and until it has left the ground; a position target in that window cancels the takeoff
        self.liftoff_pending = False
        self.spool_until_s = 0.0
        self.no_land_detect_until_s = 0.0
        self.ground_contact_s = 0.0
        self.landed_since_s = 0.0
        self.flown_since_arm = False
        self.rtl_phase = ""  # "climb", "return", "land", "done" (rover); "" outside RTL
        self.rtl_alt_m = 0.0
        # the guided mode's target (guided.py)
        self.target: GuidedTarget | None = None
        self.target_timed_out = False
        self.setpoint_times_s: deque[float] = deque(maxlen=4)
        # failsafes (failsafes.py) and the geofence (fence.py)
        self.fence_breached = False
        self.gcs_last_s: float | None = None
        self.gcs_failsafe_active = False
        self.battery_failed = False  # PX4: MAV_CMD_INJECT_FAILURE of the battery (it reads empty)
        #: message ids to send every link once, now (FENCE_STATUS on a new breach)
        self.announce: list[int] = []
        # caches: the model's state this tick, values derived from the parameters
        self._state: VehicleState | None = None
        self._param_cache: dict[str, tuple[int, Any]] = {}
        self._failsafe_cfg: FailsafeParams | None = None
        self.arming = ArmingRules(self)
        self.mode_rules = ModeRules(self)
        self.flight = FlightPhases(self)
        self.guided = GuidedTargets(self)
        self.failsafes = Failsafes(self)
        self.geofence = Geofence(self)
        self.push_model_params()
        self.model.command(self.reference)

    # -- time and state ---------------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        """Sim time, seconds since boot."""
        return self.tick_index * self.tick_s

    @property
    def state(self) -> VehicleState:
        """The model's current state (read once per tick and after arming changes)."""
        if self._state is None:
            self._state = self.model.state
        return self._state

    @property
    def ready(self) -> bool:
        """Whether the simulated estimator has converged (pre-arm 'EKF ready' check)."""
        return self.t_s >= self.ready_after_s

    @property
    def sysid(self) -> int:
        """MAVLink system id (the flavour's SYSID parameter)."""
        return int(self.params.get(self.flavour.sysid_param))

    def _tick_view(self) -> VehicleState | Kinematics:
        """What the tick's own checks read: the state if it is built already, else the model's kinematics.

        The whole state (attitude, battery, rotor speeds, ...) is then built only when telemetry or a
        command needs it; the values the checks see are the same.
        """
        if self._state is not None:
            return self._state
        kinematics = getattr(self.model, "kinematics", None)
        return self.state if kinematics is None else kinematics()

    def derived(self, of_params: Callable[[ParamTable], _T]) -> _T:
        """``of_params(self.params)``, computed again only when a parameter has changed (read every tick)."""
        key = of_params.__name__
        hit = self._param_cache.get(key)
        if hit is not None and hit[0] == self.params.version:
            return hit[1]  # type: ignore[no-any-return]
        value = of_params(self.params)
        self._param_cache[key] = (self.params.version, value)
        return value

    def failsafe_params(self) -> FailsafeParams:
        """What the tick's failsafe checks read of the parameters, derived again only when one has changed."""
        cfg = self._failsafe_cfg
        if cfg is None or cfg.version != self.params.version:
            fl = self.flavour
            cfg = self._failsafe_cfg = FailsafeParams(
                self.params.version,
                self.derived(fl.setpoint_loss),
                self.derived(fl.gcs_failsafe),
                self.derived(fl.fence),
            )
        return cfg

    def gps_fix(self) -> bool:
        """The simulated GPS has a 3D fix (by the stack's SIM_* parameters)."""
        return self.derived(self.flavour.gps)[0]

    def gps_quality(self) -> tuple[int, float]:
        """Satellites and HDOP of the simulated GPS."""
        _, sats, hdop = self.derived(self.flavour.gps)
        return sats, hdop

    def battery_override(self, cells: int) -> tuple[float | None, int | None]:
        """The battery voltage and remaining % the stack's knobs report instead of the model's (None: the model's)."""
        v, pct, _ = self.flavour.battery(self.params, self.battery_failed, cells)
        return v, pct

    # -- what the heartbeat says -------------------------------------------------------------------------
    def base_mode(self) -> int:
        """HEARTBEAT base_mode: custom-mode flag, the mode's flags and the armed bit."""
        bm: int = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | self.mode.base_flags
        if self.armed:
            bm |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return bm

    def system_status(self) -> int:
        """HEARTBEAT system_status."""
        status: int
        if self.failsafe is not None and self.armed:
            status = mav.MAV_STATE_CRITICAL
        else:
            status = mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY
        return status

    def landed_state(self) -> int:
        """EXTENDED_SYS_STATE landed_state."""
        state: int = mav.MAV_LANDED_STATE_IN_AIR
        if self.kind == "rover" or self.landed:
            state = mav.MAV_LANDED_STATE_ON_GROUND
        elif self.takeoff_z is not None:
            state = mav.MAV_LANDED_STATE_TAKEOFF
        elif self.mode.behaviour is Behaviour.LAND or self.rtl_phase == "land":
            state = mav.MAV_LANDED_STATE_LANDING
        return state

    def position_target(self) -> MotionRef:
        """The reference currently handed to the model (for POSITION_TARGET_LOCAL_NED)."""
        return self.reference

    def say(self, text: str, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        """Queue a STATUSTEXT."""
        self.statustexts.append((severity, text))

    # -- parameters -------------------------------------------------------------------------------------
    def push_model_params(self) -> None:
        """Push the generic limits implied by the autopilot parameters into the model."""
        model_params = self.model.get_params()
        for name, value in self.params.generic_values().items():
            if name in model_params:
                self.model.set_param(name, value)

    def set_param(self, name: str, value: float) -> float:
        """Set an autopilot parameter (pushing mapped limits into the model); returns the stored value."""
        stored = self.params.set(name, value)
        spec = self.params.spec(name)
        if spec.generic is not None and spec.generic in self.model.get_params():
            try:
                self.model.set_param(spec.generic, stored * spec.to_generic)
            except (KeyError, ValueError) as exc:
                raise ParamError(f"parameter {name}: the vehicle model refused {stored:g}: {exc}") from exc
        return stored

    # -- the reference handed to the model ----------------------------------------------------------------
    def capture_hold(self) -> None:
        """The hold point and heading become the vehicle's current position and heading."""
        st = self.state
        self.hold_pos = st.pos_ned_m.copy()
        self.hold_yaw = yaw_of_quat_wxyz(st.quat_wxyz)

    def set_reference(self, ref: MotionRef) -> None:
        """The reference to hand the model (at the end of this tick, if it changed)."""
        self.reference = ref

    def _hold_ref(self) -> MotionRef:
        """``of_params(self.params)``, computed again only when a parameter has changed (read every tick)."""
        if self.kind == "quad" and self.landed:
            return GROUND_IDLE
        if self.kind == "rover":
            return MotionRef(pos_ned_m=np.array([self.hold_pos[0], self.hold_pos[1], 0.0]))
        return MotionRef(pos_ned_m=self.hold_pos.copy(), yaw_rad=self.hold_yaw)

    def update_reference(self) -> None:
        """Recompute the reference after a discrete change (mode, target, takeoff)."""
        if not self.armed:
            self.set_reference(GROUND_IDLE)
            return
        b = self.mode.behaviour
        if self.liftoff_pending and self.t_s < self.spool_until_s:
            self.set_reference(GROUND_IDLE)  # motors still spooling up
        elif self.takeoff_z is not None:
            self.set_reference(MotionRef(pos_ned_m=self.hold_pos.copy(), yaw_rad=self.hold_yaw))
        elif b is Behaviour.GUIDED:
            if self.target is None or self.target_timed_out:
                self.set_reference(self._hold_ref())
            elif self.kind == "quad" and self.landed:
                if self.flavour.setpoint_takes_off and self._target_lifts_off(self.target.ref):
                    self.landed = False
                    self.flown_since_arm = True
                    self.no_land_detect_until_s = self.t_s + 3.0
                    self.set_reference(self.target.ref)
                else:
                    self.set_reference(GROUND_IDLE)
            else:
                self.set_reference(self.target.ref)
        elif b in (Behaviour.LAND, Behaviour.RTL):
            pass  # recomputed every tick
        else:
            self.set_reference(self._hold_ref())

    def _target_lifts_off(self, ref: MotionRef) -> bool:
        """What the tick's failsafe checks read of the parameters, derived again only when one has changed."""
        z = float(self.state.pos_ned_m[2])
        if ref.pos_ned_m is not None:
            return float(ref.pos_ned_m[2]) < z - 0.3
        if ref.vel_ned_mps is not None:
            return float(ref.vel_ned_mps[2]) < -0.1
        return False

    # -- the commands (each room's, named here) -------------------------------------------------------------
    def prearm_reason(self) -> str | None:
        """Why the pre-arm checks fail now (None: they pass): :meth:`ArmingRules.prearm_reason`."""
        return self.arming.prearm_reason()

    def run_prearm_checks(self) -> Outcome:
        """MAV_CMD_RUN_PREARM_CHECKS: :meth:`ArmingRules.run_prearm_checks`."""
        return self.arming.run_prearm_checks()

    def arm(self, force: bool = False) -> Outcome:
        """Arm with the pre-arm checks (``force`` skips them): :meth:`ArmingRules.arm`."""
        return self.arming.arm(force)

    def disarm(self, force: bool = False, reason: str = "") -> Outcome:
        """Disarm; in the air only with ``force``: :meth:`ArmingRules.disarm`."""
        return self.arming.disarm(force, reason)

    def set_mode_custom(self, custom_mode: int) -> Outcome:
        """Switch to the mode whose heartbeat custom_mode is ``custom_mode``: :meth:`ModeRules.set_mode_custom`."""
        return self.mode_rules.set_mode_custom(custom_mode)

    def set_mode(self, spec: ModeSpec) -> Outcome:
        """Switch mode with the stack's entry conditions: :meth:`ModeRules.set_mode`."""
        return self.mode_rules.set_mode(spec)

    def takeoff(self, alt_m: float | None) -> Outcome:
        """MAV_CMD_NAV_TAKEOFF to ``alt_m`` above home (None: the default): :meth:`FlightPhases.takeoff`."""
        return self.flight.takeoff(alt_m)

    def land(self) -> Outcome:
        """MAV_CMD_NAV_LAND: :meth:`FlightPhases.land`."""
        return self.flight.land()

    def return_to_launch(self) -> Outcome:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH: :meth:`FlightPhases.return_to_launch`."""
        return self.flight.return_to_launch()

    def submit_target(self, ref: MotionRef) -> bool:
        """A position target in local NED; whether it is followed now: :meth:`GuidedTargets.submit_target`."""
        return self.guided.submit_target(ref)

    def reposition(self, pos_ned_m: np.ndarray, change_mode: bool) -> Outcome:
        """MAV_CMD_DO_REPOSITION to ``pos_ned_m``: :meth:`GuidedTargets.reposition`."""
        return self.guided.reposition(pos_ned_m, change_mode)

    def gcs_heartbeat(self, sysid: int) -> None:
        """A ground station's HEARTBEAT from ``sysid``: :meth:`Failsafes.gcs_heartbeat`."""
        self.failsafes.gcs_heartbeat(sysid)

    # -- the tick ---------------------------------------------------------------------------------------
    def became_ready(self) -> bool:
        """True exactly once: at the first tick the estimator is ready (home and EKF origin are set)."""
        if self.was_ready or not self.ready:
            return False
        self.was_ready = True
        return True

    def step(self, fold_max: int = 0) -> int:
        """Run the autopilot logic at the current time, then advance the model by one tick (or more).

        Returns the ticks taken: 1, or more when folding. Folding (lockstep, ``fold_max`` > 0): up to
        ``fold_max`` more ticks go into the same model call when the autopilot's logic would pass each of
        them without acting (see :meth:`_foldable`); the caller bounds ``fold_max`` by the ticks before any
        telemetry falls due (``StreamSchedule.quiet_ticks``). Only for a model whose steps
        compose (``composable_steps``: one step of n ticks is bit for bit n steps of one), so the result is
        exactly that of ticking one by one, with less Python per tick.
        """
        st = self._tick_view()
        if not self.armed:
            self.arming.report_prearm()
        if self.armed:
            self.flight.detect_landing(st)
        if self.armed:
            self.failsafes.check(st)
            self.flight.tick(st)
        if self.reference is not self.last_ref:
            try:
                self.model.command(self.reference)
            except ValueError as exc:  # the model refuses it: keep tracking the previous reference
                self.say(f"Target refused by vehicle: {exc}"[:50], mav.MAV_SEVERITY_WARNING)
                self.reference = self.last_ref
            self.last_ref = self.reference
        n = 1
        if fold_max > 0 and getattr(self.model, "composable_steps", False):
            n += self._foldable(st, fold_max)
            if n > 1 and self.geofence.active(self.failsafe_params().fence):
                self.geofence.skip_checks(range(self.tick_index + 1, self.tick_index + n))
        self._state = None
        self.model.step(self.tick_s * n)
        self._state = None
        self.tick_index += n
        return n

    def _foldable(self, st: VehicleState | Kinematics, limit: int) -> int:
        """How many of the next ``limit`` ticks this tick's model call may take along (see :meth:`step`).

        Each tick is checked as :meth:`step` would run it: flying in the guided mode (armed, no take-off or
        landing phase, no new reference, nothing queued to say, the estimator ready), no geofence check that
        could act or end of a PX4 failsafe hold among them and no avoidance within reach (fence.py), the
        ground out of reach (multicopter), no setpoint-loss or guided-target timeout, and no GCS failsafe
        change (no telemetry due: the caller's ``limit``).
        """
        if (
            not self.armed
            or self.mode.behaviour is not Behaviour.GUIDED
            or self.liftoff_pending
            or self.takeoff_z is not None
            or self.reference is not self.last_ref
            or self.statustexts
            or not self.was_ready
        ):
            return 0
        cfg = self.failsafe_params()
        fence_quiet_s = math.inf
        if self.geofence.active(cfg.fence):
            # the fence is checked at the stack's rate: fold up to its next check, or past it when nothing is
            # within reach
            fence_quiet_s = self.geofence.quiet_until_s(st, cfg.fence, limit * self.tick_s)
        if self.kind == "quad":
            if self.landed or self.ground_contact_s != 0.0:
                return 0
            horizon_s = limit * self.tick_s
            fall_m = max(float(st.vel_ned_mps[2]), 0.0) * horizon_s
            fall_m += 0.5 * FOLD_MAX_DOWN_ACCEL_MPS2 * horizon_s * horizon_s
            if -float(st.pos_ned_m[2]) - fall_m <= FOLD_GROUND_MARGIN_M:
                return 0
        n = 0
        for i in range(1, limit + 1):
            t = (self.tick_index + i) * self.tick_s  # as t_s reads at that tick
            if t + 1e-9 >= fence_quiet_s:
                break
            if self.target is not None and self.guided.target_expiry(t, cfg) is not None:
                break
            if self.failsafes.gcs_lost(t, cfg) != self.gcs_failsafe_active:
                break
            n = i
        return n
