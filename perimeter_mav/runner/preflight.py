"""The preflight: every vehicle of a run checked against the game before anything is armed.

Each check is ``pass``, ``warn`` or ``fail`` with the autopilot's own values and the limit it is held to
(:class:`Check`); any ``fail`` makes the report fail (``perimeter-mav preflight`` exits 1, ``play`` refuses
to arm unless ``--skip-preflight``). Per vehicle:

- ``gps_fix``, ``satellites``, ``hdop``: GPS_RAW_INT against a 3D fix, max(6, PX4's EKF2_REQ_NSATS)
  satellites (warn below 8), HDOP at most ArduPilot's GPS_HDOP_GOOD / 100 or 2.0 (warn above 1.4);
- ``estimator``: the EKF's flags (ArduPilot EKF_STATUS_REPORT, PX4 ESTIMATOR_STATUS): attitude, velocity
  and an absolute position, no constant-position mode, no GPS glitch;
- ``battery``: the pack's voltage against the stack's low threshold (ArduPilot BATT_LOW_VOLT, PX4
  BAT1_V_EMPTY x BAT1_N_CELLS), and the remaining charge against a reserve plus the game's expected
  minutes at a rate per minute (ArduPilot counts its % from BATT_CAPACITY since boot: judge the voltage);
- ``home``: HOME_POSITION within ``home_tolerance_m`` of where the scenario expects the vehicle (a
  one-vs-one defender at the centre, every other player below its start point), and inside the fence;
- ``parameters``: what the game will change, current -> game value (a fence parameter it lacks fails);
- ``failsafe_*``: the RC, GCS, battery (and PX4 offboard-loss) failsafes, on or off, by the stack's names;
- ``prearm``: the autopilot's own verdict (SYS_STATUS PREARM_CHECK) and what it says when asked
  (MAV_CMD_RUN_PREARM_CHECKS: its PreArm / Preflight Fail texts).

And for the game (vehicle ``game``): ``fence_radius`` (the hemisphere and every start point inside, by the
autopilot's fence margin, a stop from the capped speed and a metre) and ``fence_ceiling`` (above the
highest point the game flies to). Nothing is changed on the vehicles.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link.errors import LinkError
from perimeter_mav.link.telemetry_state import estimator_trusts_position
from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.mavwire import mavlink2 as M
from perimeter_mav.runner.autopilot_fence import SPEED_CAP_FACTOR, AutopilotFence, braking_margin_m
from perimeter_mav.runner.session import SessionError, VehicleSession, wait_ready
from perimeter_mav.runner.ticker import EventLog, Ticker
from perimeter_mav.team_scenario import TeamScenario

FloatArray = NDArray[np.float64]
Status = Literal["pass", "warn", "fail"]
TEXTS_WAIT_S = 2.0  # realtime: how long the autopilots' answers to RUN_PREARM_CHECKS are collected
_FIX_NAMES = {0: "no GPS", 1: "no fix", 2: "2D fix", 3: "3D fix", 4: "DGPS", 5: "RTK float", 6: "RTK fixed"}


class PreflightError(SessionError):
    """The preflight failed: the game is not armed (the message lists every failed check)."""


@dataclass(frozen=True, slots=True)
class Check:
    """One check of one vehicle: pass / warn / fail, the value it found, the limit it held it to."""

    vehicle: str
    name: str
    status: Status
    value: str
    limit: str = ""

    def line(self) -> str:
        """``defender  satellites  pass  10 (need >= 6, warn below 8)``."""
        limit = f" ({self.limit})" if self.limit else ""
        return f"{self.vehicle:<10} {self.name:<17} {self.status.upper():<4}  {self.value}{limit}"

    def to_json(self) -> dict[str, str]:
        """The check as plain JSON values."""
        return {"vehicle": self.vehicle, "check": self.name, "status": self.status, "value": self.value,
                "limit": self.limit}  # fmt: skip


@dataclass(frozen=True, slots=True)
class PreflightReport:
    """Every check of a run; failed when one failed."""

    checks: tuple[Check, ...]

    @property
    def ok(self) -> bool:
        """No check failed."""
        return all(c.status != "fail" for c in self.checks)

    @property
    def failures(self) -> tuple[Check, ...]:
        """The failed checks."""
        return tuple(c for c in self.checks if c.status == "fail")

    def lines(self) -> list[str]:
        """One line per check, then the verdict."""
        fails, warns = len(self.failures), sum(c.status == "warn" for c in self.checks)
        verdict = f"preflight {'PASSED' if self.ok else 'FAILED'}: {len(self.checks)} checks, {fails} failed, {warns} warnings"
        return [c.line() for c in self.checks] + [verdict]

    def to_json(self) -> dict[str, Any]:
        """``{"ok": ..., "checks": [...]}``."""
        return {"ok": self.ok, "checks": [c.to_json() for c in self.checks]}


@dataclass(frozen=True, slots=True)
class PreflightLimits:
    """The limits the preflight holds a run to (docs/flight-test.md, "Preflight")."""

    home_tolerance_m: float = 10.0
    min_satellites: int = 6
    warn_satellites: int = 8
    max_hdop: float = 2.0  # where the stack has no limit of its own
    warn_hdop: float = 1.4
    battery_reserve_pct: float = 30.0  # left at the end of the game
    battery_warn_pct: float = 10.0  # warn within this much of the requirement
    air_pct_per_min: float = 6.0  # a multicopter's use (about 15 min of flight on a pack)
    ground_pct_per_min: float = 2.0


@dataclass(frozen=True, slots=True)
class VehiclePlan:
    """What the run expects of one vehicle: where its home is, its start point, its speed, what it sets."""

    session: VehicleSession
    home_g_m: FloatArray  # where its home should be, in the game frame
    start_g_m: FloatArray
    speed_mps: float
    #: the parameters the run will set: name -> (game value, only lowered: it stays if already below)
    game_params: Mapping[str, tuple[float, bool]] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class RunPlan:
    """What the run expects of all: its fence, the hemisphere, the highest point, its expected minutes."""

    fence: AutopilotFence
    R_m: float
    top_m: float  # highest altitude above the centre any vehicle flies to
    expected_minutes: float
    gcs_failsafe: str  # [control] gcs_failsafe: the GCS failsafe the game arms ("off": none)
    limits: PreflightLimits = PreflightLimits()


def expected_minutes(
    R_m: float,
    intruders: Sequence[tuple[FloatArray, float]],
    defenders: Sequence[tuple[FloatArray, FloatArray, float]],
    takeoff_altitude_m: float,
) -> float:
    """How long the vehicles are up: the start, the game, a minute to land (what the battery must hold).

    The game: 1.5 times the slowest intruder's straight run to the perimeter (``(start, speed)``); the
    start: the climb at 1 m/s, the longest transit (``(home, start, speed)``) at twice the player's speed,
    30 s of waiting for the others and settling.
    """
    game_s = max(((math.hypot(float(a[0]), float(a[1])) - R_m) / v for a, v in intruders), default=0.0)
    transit_s = max(
        (float(np.linalg.norm(start - home)) / (2.0 * v) for home, start, v in defenders), default=0.0
    )
    return (1.5 * game_s + takeoff_altitude_m + transit_s + 30.0 + 60.0) / 60.0


def plans_for(
    ts: TeamScenario, sessions: Mapping[str, VehicleSession], fence: AutopilotFence
) -> tuple[list[VehiclePlan], RunPlan]:
    """The preflight's plans of every player of ``ts`` (its vehicles by player name), and of the run.

    Homes: a one-vs-one defender's at the centre (as ``demo`` and ``demo --sitl`` place it), every other
    player's on the ground below its start point.
    """
    base = ts.base
    exact = base.command_mode == "carrot" and base.limit_speed
    plans = []
    for player in ts.players:
        session = sessions[player.name]
        start = np.array(player.start_g_m, dtype=np.float64)
        home = (
            np.zeros(3)
            if (ts.one_vs_one and player.role == "defender")
            else np.array([start[0], start[1], 0.0])
        )
        params = planned_params(session, fence, player.speed_mps, base.gcs_failsafe, exact_speed=exact)
        plans.append(VehiclePlan(session, home, start, player.speed_mps, params))
    air_intruder = any(p.vehicle == "quad" for p in ts.intruders)
    top = max(base.R_m, base.takeoff_altitude_m, base.intruder_altitude_m if air_intruder else 0.0)
    minutes = expected_minutes(
        base.R_m,
        [(np.array(p.start_g_m), p.speed_mps) for p in ts.intruders],
        [(pl.home_g_m, pl.start_g_m, pl.speed_mps) for pl in plans if pl.session.is_air],
        base.takeoff_altitude_m,
    )
    return plans, RunPlan(fence, base.R_m, top, minutes, base.gcs_failsafe)


def planned_params(
    session: VehicleSession, fence: AutopilotFence, speed_mps: float, gcs_failsafe: str, *, exact_speed: bool
) -> dict[str, tuple[float, bool]]:
    """The parameters a game sets on ``session``: the fence's, the speed caps, the GCS failsafe's.

    ``exact_speed``: carrot mode's ``limit_speed`` sets the player's speed itself; otherwise the speed
    parameters are only lowered, to SPEED_CAP_FACTOR times it.
    """
    p = session.profile
    out = {name: (v, False) for name, v in session.fence_params(fence).items()}
    cap = speed_mps if exact_speed else SPEED_CAP_FACTOR * speed_mps
    out.update({name: (v, not exact_speed) for name, v in p.speed_limits(cap).items()})
    out.update({name: (v, False) for name, v in p.gcs_failsafe_params.get(gcs_failsafe, {}).items()})
    return out


def run_preflight(ticker: Ticker, plans: Sequence[VehiclePlan], run: RunPlan) -> PreflightReport:
    """Every check of every vehicle and of the game (module docstring); changes nothing on the vehicles."""
    for plan in plans:
        _ask_telemetry(plan.session)
    asked_s = {}
    for plan in plans:
        link = plan.session.link
        asked_s[plan.session.name] = link.clock()  # (a text may come before the ACK)
        with contextlib.suppress(LinkError):
            link.run_prearm_checks()
    if not ticker.lockstep:  # (a lockstep vehicle says it with its ACK)
        for _ in range(max(1, round(TEXTS_WAIT_S / ticker.period_s))):
            ticker.step()
    values = {plan.session.name: _read_params(plan) for plan in plans}
    checks: list[Check] = []
    for plan in plans:
        checks.extend(_vehicle_checks(plan, run, asked_s[plan.session.name], values[plan.session.name]))
    checks.extend(_game_checks(plans, run, values))
    return PreflightReport(tuple(checks))


def _ask_telemetry(session: VehicleSession) -> None:
    """GPS, battery, home and the estimator now (each answered with its message), whatever streams."""
    link = session.link
    ids = [M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_HOME_POSITION]
    ids.append(
        M.MAVLINK_MSG_ID_EKF_STATUS_REPORT
        if session.profile.ekf_status
        else M.MAVLINK_MSG_ID_ESTIMATOR_STATUS
    )
    for msg_id in ids:
        with contextlib.suppress(LinkError):
            link.request_message(msg_id)


Values = Mapping[str, float | None]  # the parameters read of one vehicle (None: it has no such parameter)


def _param(values: Values, name: str | None) -> float | None:
    return None if name is None else values.get(name)


def _read_params(plan: VehiclePlan) -> Values:
    """Every parameter the checks of one vehicle read, in one batch (lossy links: rounds of retries)."""
    p = plan.session.profile
    names = [fs.param for fs in p.failsafes] + list(plan.game_params) + list(p.battery_low_params)
    names += [n for n in (p.hdop_limit_param, p.min_sats_param, _margin_param(plan.session)) if n is not None]
    try:
        return plan.session.link.get_params(names)
    except LinkError:
        return {}


def _vehicle_checks(plan: VehiclePlan, run: RunPlan, asked_s: float, values: Values) -> list[Check]:
    s = plan.session
    return [
        *_gps_checks(s, run.limits, values),
        _estimator_check(s),
        _battery_check(s, run, values),
        _home_check(plan, run),
        _params_check(plan, values),
        *_failsafe_checks(plan, run, values),
        _prearm_check(s, asked_s),
    ]


def _gps_checks(s: VehicleSession, lim: PreflightLimits, values: Values) -> list[Check]:
    gps, name = s.link.gps, s.name
    if gps is None:
        return [Check(name, "gps_fix", "fail", "no GPS_RAW_INT received", "need a 3D fix")]
    fix = f"{_FIX_NAMES.get(gps.fix_type, '?')} (fix type {gps.fix_type})"
    out = [Check(name, "gps_fix", "pass" if gps.fix_type >= 3 else "fail", fix, "need >= 3, a 3D fix")]
    need = max(lim.min_satellites, int(_param(values, s.profile.min_sats_param) or 0))
    sats = gps.satellites
    status: Status = (
        "fail" if sats is None or sats < need else ("warn" if sats < lim.warn_satellites else "pass")
    )
    out.append(
        Check(name, "satellites", status, str(sats), f"need >= {need}, warn below {lim.warn_satellites}")
    )
    good = _param(values, s.profile.hdop_limit_param)
    limit = good / 100.0 if good else lim.max_hdop
    where = f"{s.profile.hdop_limit_param} / 100" if good else "no limit of the stack's"
    hdop = gps.hdop
    status = "fail" if hdop is None or hdop > limit else ("warn" if hdop > lim.warn_hdop else "pass")
    value = "unknown" if hdop is None else f"{hdop:.2f}"
    out.append(
        Check(name, "hdop", status, value, f"need <= {limit:.2f} ({where}), warn above {lim.warn_hdop:g}")
    )
    return out


def _estimator_check(s: VehicleSession) -> Check:
    link = s.link
    flags = link.ekf_flags if s.profile.ekf_status else link.estimator_flags
    what = "EKF_STATUS_REPORT" if s.profile.ekf_status else "ESTIMATOR_STATUS"
    need = "attitude, velocity, absolute position; no constant-position mode, no GPS glitch"
    if flags is None:
        return Check(s.name, "estimator", "warn", f"no {what} received", need)
    ok = estimator_trusts_position(flags, px4=not s.profile.ekf_status)
    return Check(s.name, "estimator", "pass" if ok else "fail", f"{what} flags 0x{flags:x}", need)


def _battery_check(s: VehicleSession, run: RunPlan, values: Values) -> Check:
    link, lim, p = s.link, run.limits, s.profile
    sys = link.sys_status
    if sys is None or sys.voltage_battery_v is None:
        return Check(s.name, "battery", "warn", "no battery reported (SYS_STATUS)", "")
    volts = sys.voltage_battery_v
    low, limit_text = _low_voltage(s, values)
    rate = lim.air_pct_per_min if p.is_air else lim.ground_pct_per_min
    need = lim.battery_reserve_pct + run.expected_minutes * rate
    pct = sys.battery_remaining_pct
    value = f"{volts:.2f} V, {'?' if pct is None else pct} %"
    if p.battery_pct_counted:
        value += f" (% counted from {p.battery_pct_counted} since boot: the voltage tells)"
    limit = (
        f"{limit_text}; need >= {need:.0f} % ({lim.battery_reserve_pct:g} % reserve + "
        f"{run.expected_minutes:.1f} min x {rate:g} %/min)"
    )
    # a % counted since boot (100 at boot whatever the pack) with no low-voltage threshold judges nothing
    # (ArduPilot with BATT_LOW_VOLT 0, its default: a nearly empty pack passed on real SITL)
    blind = low is None and p.battery_pct_counted is not None
    status: Status = "pass"
    if (low is not None and volts <= low) or (pct is not None and pct < need):
        status = "fail"
    elif (
        blind
        or (low is not None and volts <= 1.05 * low)
        or (pct is not None and pct < need + lim.battery_warn_pct)
    ):
        status = "warn"
    if blind:
        limit = f"{limit_text}: the pack is not judged, set it; need >= {need:.0f} % of a counted charge"
    return Check(s.name, "battery", status, value, limit)


def _low_voltage(s: VehicleSession, values: Values) -> tuple[float | None, str]:
    """The stack's own low-voltage threshold of the pack (None: it has none set), and how it is named."""
    names = s.profile.battery_low_params
    if len(names) == 1:
        low = _param(values, names[0])
        return (low, f"above {names[0]} {low:.2f} V") if low else (None, f"{names[0]} not set")
    if len(names) == 2:
        cell, cells = _param(values, names[0]), _param(values, names[1])
        if cell and cells:
            return (
                cell * cells,
                f"above {names[0]} {cell:.2f} V x {names[1]} {cells:g} = {cell * cells:.2f} V",
            )
    return None, "no low-voltage threshold known"


def _home_check(plan: VehiclePlan, run: RunPlan) -> Check:
    s, lim = plan.session, run.limits
    home = s.link.home
    if home is None:
        return Check(
            s.name, "home", "fail", "no HOME_POSITION", f"within {lim.home_tolerance_m:g} m of its place"
        )
    here = run.fence.center.to_enu(home[0], home[1], home[2])
    off = math.hypot(float(here[0] - plan.home_g_m[0]), float(here[1] - plan.home_g_m[1]))
    inside = run.fence.radius_m - math.hypot(float(here[0]), float(here[1]))
    value = (
        f"{home[0]:.7f}, {home[1]:.7f}, {home[2]:.1f} m: {off:.1f} m from where the scenario expects it "
        f"({np.round(plan.home_g_m[:2], 1).tolist()} in the game frame), "
        + (f"{inside:.1f} m inside the fence" if inside > 0 else f"{-inside:.1f} m outside the fence")
    )
    status: Status = "pass" if off <= lim.home_tolerance_m and inside > 0 else "fail"
    return Check(s.name, "home", status, value, f"within {lim.home_tolerance_m:g} m, inside the fence")


def _params_check(plan: VehiclePlan, values: Values) -> Check:
    s = plan.session
    parts, missing = [], []
    for name, (value, only_lower) in plan.game_params.items():
        now = _param(values, name)
        if now is None:
            missing.append(name)
        elif only_lower and now <= value:
            parts.append(f"{name} {now:g} (stays)")
        else:
            parts.append(f"{name} {now:g} -> {value:g}")
    fence = s.profile.fence
    fence_names = set() if fence is None else set(s.profile.fence_params("land", 1.0))
    lacking = [n for n in missing if n in fence_names]
    status: Status = "fail" if lacking else ("warn" if missing else "pass")
    text = ", ".join(parts) or "none"
    if missing:
        text += f"; not on this autopilot: {', '.join(missing)}"
    return Check(s.name, "parameters", status, text, "current -> game value; restored after the game")


def _failsafe_checks(plan: VehiclePlan, run: RunPlan, values: Values) -> list[Check]:
    s = plan.session
    out = []
    for fs in s.profile.failsafes:
        value = _param(values, fs.param)
        if value is None:
            out.append(
                Check(s.name, f"failsafe_{fs.kind.replace(' ', '_')}", "warn", f"{fs.param} not found")
            )
            continue
        off = value in fs.off_values
        words = (fs.words or {}).get(round(value), "")
        text = f"{fs.param} {value:g}: " + ("off" if off else f"on{', ' + words if words else ''}")
        status: Status = "pass"
        armed = s.profile.gcs_failsafe_params.get(run.gcs_failsafe, {})
        if fs.param in armed:
            text += f" -> {armed[fs.param]:g} for the game ([control] gcs_failsafe = {run.gcs_failsafe})"
        elif fs.kind == "GCS" and off:
            status = "warn"
            lands = fs.param in s.profile.gcs_failsafe_params.get("land", {})
            text += " (a lost ground-station link does nothing" + (
                ": [control] gcs_failsafe)" if lands else ")"
            )
        elif fs.kind == "battery" and off:
            status = "warn"
            text += " (a low battery only warns)"
        elif fs.kind == "RC" and not off:
            text += " (keep the RC transmitter on and in hand: without it this failsafe fires)"
        elif fs.kind == "offboard loss":
            text += " (when the runner's setpoints stop: [control] gcs_failsafe sets it for the game)"
        out.append(Check(s.name, f"failsafe_{fs.kind.replace(' ', '_')}", status, text))
    return out


def _prearm_check(s: VehicleSession, asked_s: float) -> Check:
    link = s.link
    said = [
        st.text for st in link.statustexts if st.rx_mono_s >= asked_s and s.profile.is_prearm_text(st.text)
    ]
    verdict = s.profile.prearm_verdict(link.sys_status)
    words = f': "{said[-1]}"' if said else ""
    if verdict is False or said:
        return Check(
            s.name, "prearm", "fail", f"the autopilot's pre-arm checks fail{words}", "its own verdict"
        )
    if verdict is None:
        return Check(s.name, "prearm", "warn", "no pre-arm verdict reported (SYS_STATUS PREARM_CHECK)", "")
    return Check(s.name, "prearm", "pass", "the autopilot's pre-arm checks pass", "its own verdict")


def _game_checks(plans: Sequence[VehiclePlan], run: RunPlan, values: Mapping[str, Values]) -> list[Check]:
    fence = run.fence
    margins = [
        braking_margin_m(
            plan.speed_mps, _param(values[plan.session.name], _margin_param(plan.session)) or 0.0
        )
        for plan in plans
    ]
    margin = max(margins, default=braking_margin_m(0.0, 0.0))
    reach = max([run.R_m, *(math.hypot(float(p.start_g_m[0]), float(p.start_g_m[1])) for p in plans)])
    need = reach + margin
    status: Status = "pass" if fence.radius_m >= need else "fail"
    radius = Check(
        "game", "fence_radius", status,
        f"{fence.radius_m:g} m about the centre; the game reaches {reach:.1f} m (R and the start points)",
        f"need >= {need:.1f} m: {reach:.1f} + {margin:.1f} m (the autopilot's fence margin, a stop from "
        f"{SPEED_CAP_FACTOR:g} x the player's speed, 1 m)",
    )  # fmt: skip
    top = run.top_m + 2.0
    ceiling = Check(
        "game", "fence_ceiling", "pass" if fence.altitude_m >= top else "fail",
        f"{fence.altitude_m:g} m above the centre; the game flies up to {run.top_m:g} m",
        f"need >= {top:g} m",
    )  # fmt: skip
    return [radius, ceiling]


def _margin_param(s: VehicleSession) -> str | None:
    fence = s.profile.fence
    return None if fence is None else fence.margin_param


def preflight_on_links(
    ts: TeamScenario,
    urls: Mapping[str, str],
    *,
    center: tuple[float, float, float] | None = None,
    lockstep: bool = False,
    signing_key: str | None = None,
    log: Callable[[str], None] = print,
    warn: Callable[[str], None] | None = None,
) -> PreflightReport:
    """``perimeter-mav preflight``: every player's vehicle (``urls`` by player name) connected and checked.

    They are waited for to be ready as long as the scenario's ``ready_timeout_s`` (not ready is reported,
    not raised). A vehicle that cannot be reached fails its ``link`` check. Nothing is armed or changed.
    """
    base = ts.base
    links: dict[str, VehicleLink] = {}
    try:
        for p in ts.players:
            links[p.name] = VehicleLink(urls[p.name], name=p.name, signing_key=signing_key)
        ticker = Ticker(list(links.values()), lockstep=lockstep, period_s=base.dt_s)
        events = EventLog(lambda: ticker.sim_time_s, log=log, warn=warn)
        sessions = {
            p.name: VehicleSession(
                p.name, links[p.name], ticker, events, is_air=p.role == "defender" or p.vehicle == "quad"
            )
            for p in ts.players
        }
        ticker.sync()
        unreachable = []
        for name, session in sessions.items():
            try:
                session.connect()
                session.request_streams(10.0, attitude=False, origin=True)
            except (LinkError, SessionError) as exc:
                unreachable.append(
                    Check(name, "link", "fail", str(exc), "a heartbeat of the vehicle the scenario needs")
                )
        if unreachable:
            return PreflightReport(tuple(unreachable))
        try:
            wait_ready(ticker, events, list(sessions.values()), base.ready_timeout_s)
        except SessionError as exc:
            events(f"{exc}; checking anyway", "warning")
        fence = AutopilotFence(
            GeoOrigin(*(center or base.center)), base.fence_radius, base.fence_altitude, base.fence_action
        )
        plans, run = plans_for(ts, sessions, fence)
        return run_preflight(ticker, plans, run)
    finally:
        for link in links.values():
            link.close()
