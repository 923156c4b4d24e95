"""An in-memory vehicle behind VehicleLink's interface: the runner's rules tested without processes.

:class:`FakeLink` answers what the runner asks of a :class:`~perimeter_mav.link.vehicle_link.VehicleLink`
(heartbeat, readiness, modes, arming, takeoff, parameters, setpoints, lockstep advances) from a small
kinematic vehicle with ArduPilot's semantics (Copter: GUIDED, NAV_TAKEOFF, a target before the climb is
done cancels the takeoff, BRAKE; Rover: GUIDED, HOLD). It is instant and deterministic: a lockstep advance
steps the vehicle at once and answers with its ACK, so a whole game takes milliseconds. Faults are scripted
per vehicle (:class:`Faults`): a refused or unanswered command, a mode change or a disarm at a sim time,
an estimator that never gets a position, a vehicle that cannot move.

The end-to-end tests (tests/loopback) fly the same rules on real perimeter-sim processes; these tests pin
the rules themselves, each in isolation.
"""

from __future__ import annotations

import collections
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.clocksync import ClockSync
from perimeter_mav.link.errors import CommandRefusedError, CommandTimeoutError, LinkLostError
from perimeter_mav.link.missions import MissionItem
from perimeter_mav.link.telemetry_state import GpsFix
from perimeter_mav.link.vehicle_link import Heartbeat, LinkCounters, LocalState, StatusText, SysStatus
from perimeter_mav.mavwire import MAV_CMD_LOCKSTEP_ADVANCE
from perimeter_mav.mavwire import mavlink2 as M

SUBSTEP_MS = 10
CLIMB_MPS = 1.0
POSITION_GAIN_PER_S = 4.0


@dataclass(slots=True)
class Faults:
    """What a fake vehicle does wrong (all off by default)."""

    lose_ack: set[str] = field(default_factory=set)  # "arm", "mode", "takeoff": done, but no ACK (once each)
    refuse: set[str] = field(default_factory=set)  # "arm", "mode": refused, not done
    arm_rejected_until_ms: int | None = None  # arming TEMPORARILY_REJECTED (PX4's words) until this sim time
    mode_at_ms: tuple[int, str] | None = None  # a pilot switches it to this mode at this sim time
    disarm_at_ms: int | None = None  # it disarms itself at this sim time
    ekf_never_ready: bool = False  # its estimator never gets an absolute position
    stuck: bool = False  # it does not move (a rover off its wheels)
    missing_params: set[str] = field(default_factory=set)  # parameters it does not have


@dataclass(slots=True)
class _Ack:
    command: int
    result: int
    result_param2: int = 0
    progress: int = 255  # "unverifiable": the driver does not count the interval's frames

    def get_seq(self) -> int:
        return 0


class FakeLink:
    """A vehicle in memory behind the link interface (see the module docstring)."""

    def __init__(
        self,
        name: str,
        *,
        kind: str,
        home: tuple[float, float, float],
        autopilot: str = "ardupilot",
        sysid: int = 1,
        faults: Faults | None = None,
        params: dict[str, float] | None = None,
    ) -> None:
        assert kind in ("copter", "rover") and autopilot in ("ardupilot", "px4")
        self.name = name
        self.autopilot = autopilot
        self.kind = kind
        self.endpoint = f"fake:{name}"
        self.faults = faults or Faults()
        self.sysid = sysid
        self._home_geo = home
        self.params: dict[str, float] = {
            "WPNAV_SPEED": 1000.0,
            "WPNAV_SPEED_UP": 250.0,
            "WPNAV_SPEED_DN": 150.0,
            "CRUISE_SPEED": 2.0,
            "WP_SPEED": 0.0,
            "FS_GCS_ENABLE": 0.0,
            "FS_ACTION": 2.0,
            # the fence (ArduPilot's and PX4's names: the profile picks its own)
            "FENCE_ENABLE": 0.0,
            "FENCE_TYPE": 7.0,
            "FENCE_ALT_MAX": 100.0,
            "FENCE_ACTION": 1.0,
            "FENCE_MARGIN": 2.0,
            "GF_ACTION": 2.0,
            "GF_MAX_VER_DIST": 0.0,
            "MPC_XY_VEL_MAX": 12.0,
            "MPC_Z_VEL_MAX_UP": 3.0,
            "MPC_Z_VEL_MAX_DN": 1.5,
            "RO_SPEED_LIM": 2.0,
            "COM_OBL_RC_ACT": 0.0,
        }
        self.params.update(params or {})
        self.fence_items: list[MissionItem] = []  # the mission protocol's fence, kept as uploaded
        self.param_writes: list[tuple[str, float]] = []
        self.mode = "STABILIZE" if kind == "copter" and autopilot == "ardupilot" else "MANUAL"
        self.armed_ = False
        self.t_ms = 0
        self.pos_ned = np.zeros(3)
        self.vel_ned = np.zeros(3)
        self.takeoff_alt: float | None = None
        self.takeoffs_cancelled = 0
        self.target: tuple[np.ndarray | None, np.ndarray | None] | None = None
        self.setpoints: list[tuple[int, np.ndarray | None, np.ndarray | None]] = []  # (t_ms, pos, vel)
        self.commands: list[tuple[int, str]] = []  # (t_ms, what)
        # the link's side
        self.local: LocalState | None = None
        self.heartbeat: Heartbeat | None = None
        self.attitude_q = np.array([1.0, 0.0, 0.0, 0.0])
        self.acks: dict[int, list[_Ack]] = {}
        self.statustexts: collections.deque[StatusText] = collections.deque(maxlen=200)
        self.counters = LinkCounters()
        self.clock_sync = ClockSync()
        self.link_timeout_s = 2.0
        self.on_statustext = None
        self.on_message = None
        self.gps = GpsFix(3, 12, 0.8, 1.2, time.monotonic())
        self.global_pos = home
        self.fence_status = None
        self.fence_breach_text: StatusText | None = None
        self.estimator_flags: int | None = None
        self.keepalive = None
        self.taps: list[object] = []
        self.dedupe = False
        self.defer_setpoints = False
        self.rx_frames = 0
        self.seq_rx_index: dict[int, int] = {}
        self.setpoint_stamp_ms = 0
        self.has_pending = False
        self.silent = False
        self._r, self._w = os.pipe()
        self._local_seq = 0

    # ----------------------------------------------------------------- plumbing
    def close(self) -> None:
        for fd in (self._r, self._w):
            os.close(fd)

    def fileno(self) -> int:
        return self._r

    def clock(self) -> float:
        return time.monotonic()

    def pump(self, *, until_position: bool = False) -> int:
        return 0

    def wait(self, timeout_s: float) -> None:
        return None

    def wait_until(self, predicate, timeout_s, what, *, pump=None):
        deadline = time.monotonic() + timeout_s
        while True:
            value = predicate()
            if value:
                return value
            if time.monotonic() >= deadline:
                raise LinkLostError(f"{self.name}: no {what} within {timeout_s:.1f} s from {self.endpoint}")
            if pump is not None:
                pump()

    def raise_if_unusable(self) -> None:
        return None

    def check_alive(self) -> None:
        return None

    def age_s(self) -> float:
        return 99.0 if self.silent else 0.0

    def vehicle_time_s(self) -> float | None:
        return None

    def last_statustext(self, *, since_s: float = -math.inf, prefix: str = "") -> StatusText | None:
        return self.statustexts[-1] if self.statustexts else None

    def say(self, text: str, severity: int = 6) -> None:
        st = StatusText(severity, text, time.monotonic())
        self.statustexts.append(st)
        if self.on_statustext is not None:
            self.on_statustext(self, st)

    # ----------------------------------------------------------------- state
    @property
    def armed(self) -> bool:
        return self.armed_

    @property
    def mode_name(self) -> str:
        return self.mode

    def in_mode(self, name: str) -> bool:
        return self.mode == name

    @property
    def ready(self) -> bool:
        return not self.faults.ekf_never_ready

    @property
    def ekf_has_position(self) -> bool:
        return self.ready

    @property
    def ekf_flags(self) -> int:
        return 0x33F if self.ready else 0x81  # (ArduPilot ready; attitude in constant-position mode)

    @property
    def sys_status(self) -> SysStatus:
        bit = M.MAV_SYS_STATUS_PREARM_CHECK
        volts = 16.2 if self.kind == "copter" else 12.4
        return SysStatus(bit, bit, bit if self.ready else 0, volts, 90)

    @property
    def landed_state(self) -> int:
        if self.kind == "rover" or self.pos_ned[2] > -0.05:
            return M.MAV_LANDED_STATE_ON_GROUND
        return M.MAV_LANDED_STATE_TAKEOFF if self.takeoff_alt is not None else M.MAV_LANDED_STATE_IN_AIR

    @property
    def home(self) -> tuple[float, float, float, np.ndarray]:
        return (*self._home_geo, np.zeros(3))

    @property
    def origin_geo(self) -> tuple[float, float, float]:
        return self._home_geo

    def geo_origin(self) -> GeoOrigin:
        return GeoOrigin(*self._home_geo)

    @property
    def guided(self) -> bool:
        return self.mode == ("GUIDED" if self.autopilot == "ardupilot" else "OFFBOARD")

    def _beat(self) -> None:
        armed = M.MAV_MODE_FLAG_SAFETY_ARMED if self.armed_ else 0
        mav_type = M.MAV_TYPE_QUADROTOR if self.kind == "copter" else M.MAV_TYPE_GROUND_ROVER
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | armed
        autopilot = M.MAV_AUTOPILOT_ARDUPILOTMEGA if self.autopilot == "ardupilot" else M.MAV_AUTOPILOT_PX4
        self.heartbeat = Heartbeat(self.sysid, 1, autopilot, mav_type, base, 0, 4)

    def _publish(self) -> None:
        self._local_seq += 1
        self.local = LocalState(
            self.t_ms / 1000.0, self.pos_ned.copy(), self.vel_ned.copy(), time.monotonic(), self._local_seq
        )
        self._beat()

    # ----------------------------------------------------------------- handshake, requests
    def connect(self, timeout_s: float = 10.0, *, pump=None) -> Heartbeat:
        self._publish()
        assert self.heartbeat is not None
        return self.heartbeat

    def send_gcs_heartbeat(self) -> None:
        return None

    def send_timesync(self) -> None:
        return None

    def request_interval(self, message_id: int, rate_hz: float, *, required: bool = True) -> None:
        return None

    def request_message(self, message_id: int) -> None:
        return None

    def run_prearm_checks(self) -> None:
        if not self.ready:
            self.say("PreArm: EKF3 waiting for GPS config data", 3)

    # ----------------------------------------------------------------- commands
    def _command(self, what: str) -> bool:
        """Whether the command is carried out; raises for a refusal or a lost ACK (after carrying it out)."""
        self.commands.append((self.t_ms, what))
        if what in self.faults.refuse:
            raise CommandRefusedError(self.name, what, "MAV_RESULT_DENIED", None)
        return True

    def _answered(self, what: str) -> None:
        if what in self.faults.lose_ack:
            self.faults.lose_ack.discard(what)
            raise CommandTimeoutError(f"{self.name}: no answer to {what} after 4 attempts")

    def send_set_mode(self, name: str) -> None:
        self._command("mode")
        if name == "OFFBOARD" and not any(t >= self.t_ms - 500 for t, _, _ in self.setpoints):
            # PX4: OFFBOARD only while setpoints already stream
            raise CommandRefusedError(self.name, "mode", "MAV_RESULT_DENIED", "Offboard: no setpoints")
        self.mode = name
        if name in ("BRAKE", "HOLD", "AUTO.LOITER"):
            self.target = None
        self._beat()
        self._answered("mode")

    def command_long(self, command: int, params: tuple[float, ...] = (), **_kw: object) -> _Ack:
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            self._command("arm")
            until_ms = self.faults.arm_rejected_until_ms
            if params and params[0] == 1 and until_ms is not None and self.t_ms < until_ms:
                why = "Arming denied: Resolve system health failures first"
                raise CommandRefusedError(self.name, "arm", "MAV_RESULT_TEMPORARILY_REJECTED", why)
            if params and params[0] == 1 and not self.ready:
                raise CommandRefusedError(self.name, "arm", "MAV_RESULT_FAILED", "PreArm: EKF not ready")
            self.armed_ = bool(params and params[0] == 1)
            self._beat()
            self._answered("arm")
        return _Ack(command, M.MAV_RESULT_ACCEPTED)

    def takeoff(self, alt_m: float) -> None:
        self._command("takeoff")
        if self.kind == "copter" and self.armed_ and self.guided:
            self.takeoff_alt = alt_m
        self._answered("takeoff")

    def get_param(self, name: str, **_kw: object) -> float:
        if name in self.faults.missing_params or name not in self.params:
            raise CommandTimeoutError(
                f"{self.name}: no PARAM_VALUE for {name} (does this autopilot have it?)"
            )
        return self.params[name]

    def get_params(self, names, **_kw: object) -> dict[str, float | None]:
        return {n: (None if n in self.faults.missing_params else self.params.get(n)) for n in names}

    def download_mission(
        self, mission_type: int = M.MAV_MISSION_TYPE_FENCE, **_kw: object
    ) -> list[MissionItem]:
        return list(self.fence_items)

    def upload_mission(self, items, mission_type: int = M.MAV_MISSION_TYPE_FENCE, **_kw: object) -> None:
        self.commands.append((self.t_ms, "fence"))
        self.fence_items = list(items)

    def clear_mission(self, mission_type: int = M.MAV_MISSION_TYPE_FENCE, **_kw: object) -> None:
        self.fence_items = []

    def set_param(self, name: str, value: float, **_kw: object) -> float:
        if name in self.faults.missing_params:
            raise CommandTimeoutError(f"{self.name}: no answer to PARAM_SET {name} = {value}")
        self.params[name] = float(value)
        self.param_writes.append((name, float(value)))
        return float(value)

    # ----------------------------------------------------------------- setpoints
    def send_local_setpoint(self, pos_ned_m=None, vel_ned_mps=None, yaw_rad=None) -> float:
        pos = None if pos_ned_m is None else np.array(pos_ned_m, dtype=float)
        vel = None if vel_ned_mps is None else np.array(vel_ned_mps, dtype=float)
        self.setpoints.append((self.t_ms, pos, vel))
        ardupilot_takeoff = self.autopilot == "ardupilot" and self.takeoff_alt is not None
        if ardupilot_takeoff and self.landed_state == M.MAV_LANDED_STATE_ON_GROUND:
            self.takeoff_alt = None  # ArduCopter: a target before lift-off cancels the takeoff
            self.takeoffs_cancelled += 1
        self.target = (pos, vel)
        self.setpoint_stamp_ms += 1
        return time.monotonic()

    def send_global_setpoint(self, lat_deg, lon_deg, alt_m, vel_ned_mps=None) -> float:
        pos = self.geo_origin().to_ned(lat_deg, lon_deg, alt_m)
        return self.send_local_setpoint(pos, vel_ned_mps)

    def resend_last_setpoint(self) -> None:
        return None

    # ----------------------------------------------------------------- lockstep
    def advance(self, dt_s: float) -> None:
        self.acks.setdefault(MAV_CMD_LOCKSTEP_ADVANCE, []).append(
            _Ack(MAV_CMD_LOCKSTEP_ADVANCE, M.MAV_RESULT_ACCEPTED, self.t_ms)
        )

    def advance_to(self, target_ms: int, *, attempt: int = 0) -> None:
        while self.t_ms < target_ms:
            self._substep(min(SUBSTEP_MS, target_ms - self.t_ms))
        self._publish()
        self.acks.setdefault(MAV_CMD_LOCKSTEP_ADVANCE, []).append(
            _Ack(MAV_CMD_LOCKSTEP_ADVANCE, M.MAV_RESULT_ACCEPTED, target_ms)
        )

    def _substep(self, dt_ms: int) -> None:
        f = self.faults
        self.t_ms += dt_ms
        if f.mode_at_ms is not None and self.t_ms >= f.mode_at_ms[0]:
            self.mode = f.mode_at_ms[1]
            self.say(f"Mode changed to {self.mode} by the pilot", 6)
            f.mode_at_ms = None
        if f.disarm_at_ms is not None and self.t_ms >= f.disarm_at_ms:
            self.armed_ = False
            self.say("Disarming motors", 6)
            f.disarm_at_ms = None
        self.vel_ned = self._velocity()
        self.pos_ned = self.pos_ned + self.vel_ned * (dt_ms / 1000.0)
        if self.pos_ned[2] > 0.0 or self.kind == "rover":
            self.pos_ned[2] = 0.0
            self.vel_ned[2] = 0.0

    def _velocity(self) -> np.ndarray:
        if not self.armed_ or self.faults.stuck or not self.guided:
            return np.zeros(3)
        if self.takeoff_alt is not None:
            if -self.pos_ned[2] >= self.takeoff_alt:
                self.takeoff_alt = None
                return np.zeros(3)
            return np.array([0.0, 0.0, -CLIMB_MPS])
        pos_target = None if self.target is None else self.target[0]
        lifts = self.autopilot == "px4" and pos_target is not None and pos_target[2] < -0.1
        if self.kind == "copter" and self.pos_ned[2] > -0.05 and not lifts:
            return np.zeros(3)  # on the ground: only a takeoff (ArduPilot) or a target above (PX4) lifts it
        if self.target is None:
            return np.zeros(3)
        pos, vel = self.target
        out = np.zeros(3) if vel is None else vel.copy()
        if pos is not None:
            # toward a position target at most at the autopilot's own speed limit (WPNAV_SPEED in cm/s,
            # CRUISE_SPEED in m/s), as its position controller does
            cap = self.params["WPNAV_SPEED"] / 100.0 if self.kind == "copter" else self.params["CRUISE_SPEED"]
            pull = POSITION_GAIN_PER_S * (pos - self.pos_ned)
            n = float(np.linalg.norm(pull))
            out = out + (pull if n <= cap else pull * (cap / n))
        return out
