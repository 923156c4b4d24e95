"""Typed records of a game: what the runner produces and every consumer reads by attribute.

:class:`TickRecord` (one cross-feedback tick, handed to the recorders), :class:`GameEvent` (an event with
its level), :class:`TerminalRecord` (both positions at an event, interpolated inside the last tick),
:class:`LoopSummary`, :class:`FirstOrder`, :class:`LinkSummary` and :class:`GameResult` (the whole outcome).
JSON exists only at the edge: :meth:`GameResult.to_json` writes exactly the keys docs/runner.md promises
("Result JSON"), :meth:`GameResult.from_json` reads them back (the experiments' store, a replay).

This module sits below the runner and the telemetry (both import it); it imports nothing of either.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Level = Literal["debug", "info", "notice", "warning", "error", "critical", "alert", "emergency"]
Vec3 = tuple[float, float, float]

#: who wins by which terminal event (the others have no winner)
WINNER_OF_EVENT: dict[str, str] = {"breach": "intruder", "capture": "defender", "defender_base": "defender"}


def winner_of(event: str) -> str | None:
    """The winner of a terminal event (None for timeout, aborted, link_lost, ...)."""
    return WINNER_OF_EVENT.get(event)


def _vec(v: FloatArray | None) -> Vec3 | None:
    if v is None:
        return None
    x, y, z = (float(c) for c in v)
    return (x, y, z)


@dataclass(frozen=True, slots=True)
class GameEvent:
    """A time-stamped event of the game's log: the runner's own, or a vehicle's STATUSTEXT."""

    t_s: float  # the loop's time (sim time in lockstep)
    text: str
    level: Level = "info"

    def to_json(self) -> dict[str, Any]:
        """``{"t_s", "text", "level"}``."""
        return {"t_s": round(self.t_s, 6), "text": self.text, "level": self.level}


@dataclass(frozen=True, slots=True)
class TickRecord:
    """One cross-feedback tick, game frame G (``docs/architecture.md``)."""

    t_s: float  # game time
    tick: int
    defender_pos_g_m: FloatArray  # (3,)
    intruder_pos_g_m: FloatArray  # (3,)
    defender_vel_g_mps: FloatArray | None = None  # (3,)
    intruder_vel_g_mps: FloatArray | None = None  # (3,)
    defender_quat_wxyz: FloatArray | None = None  # (4,) body FRD -> the defender's local NED
    defender_cmd_g_m: FloatArray | None = None  # (3,) the commanded point (segment end)
    intruder_cmd_g_m: FloatArray | None = None  # (3,)
    defender_aim_g_m: FloatArray | None = None  # (3,) where the defender's strategy aims
    intruder_aim_g_m: FloatArray | None = None  # (3,)
    decision_latency_us: float = float("nan")  # newer state's arrival -> last setpoint out
    setpoint_age_ms: float = float("nan")  # age of the state decided on (the older one), vehicle clock
    defender_mode: str | None = None
    intruder_mode: str | None = None


@dataclass(frozen=True, slots=True)
class TerminalRecord:
    """Both positions at a terminal event (or at the defender's reaching the base), at its instant."""

    event: str
    t_s: float
    defender_pos_g_m: FloatArray
    intruder_pos_g_m: FloatArray


@dataclass(frozen=True, slots=True)
class LoopSummary:
    """The loop statistics of a game."""

    ticks: int = 0
    rate_hz: float = 0.0
    wall_s: float = 0.0
    realtime_factor: float | None = None
    decision_latency_us_median: float | None = None
    decision_latency_us_p99: float | None = None
    setpoint_age_ms_median: float | None = None
    setpoint_age_ms_max: float | None = None
    state_skew_ms_max: float | None = None
    lockstep_repeats: int = 0
    # Where the decision latency goes, medians per tick (in lockstep each tick's three add up to its latency):
    # the newer state's arrival -> deciding (the rest of its datagram, supervision, the terminal check);
    # deciding (both strategies, their setpoints encoded); the tick's datagrams out (lockstep: the advances).
    state_to_decision_us_median: float | None = None
    decision_compute_us_median: float | None = None
    send_us_median: float | None = None
    runner_cpu_ms_per_tick: float | None = None  # the runner process's CPU time over the game, per tick
    start_s: float | None = None  # wall seconds from every vehicle connected to the game's start


@dataclass(frozen=True, slots=True)
class FirstOrder:
    """The same game as point particles under perfect control: the theory a run is compared with."""

    winner: str | None
    terminal_event: str
    t_final_s: float | None
    l_d_over_R: float | None
    l_s_over_R: float | None


@dataclass(frozen=True, slots=True)
class LinkSummary:
    """What went over one vehicle's link."""

    endpoint: str
    rx_messages: int = 0
    rx_bad: int = 0
    rx_bad_signature: int = 0
    rx_duplicate: int = 0
    rx_stale_position: int = 0
    tx_messages: int = 0
    timesync_rtt_ms: float | None = None
    clock_rate: float | None = None
    tx_bytes: int = 0  # every byte sent, the whole run
    rx_bytes: int = 0  # every byte received, the whole run
    tx_Bps: float | None = None  # bytes per second sent during the game (its wall time)
    rx_Bps: float | None = None  # bytes per second received during the game


@dataclass(frozen=True, slots=True)
class BaseRecord:
    """Both positions when the defender reached the base."""

    t_s: float
    defender_pos_g_m: Vec3
    intruder_pos_g_m: Vec3


FIRST_ORDER_KEYS = ("winner", "terminal_event", "t_final_s", "l_d_over_R", "l_s_over_R")
#: where a team game ran (TeamResult.where; a replay: where it was read from): the keys its result JSON may carry
WHERE_KEYS = ("urls", "autopilot", "vehicles", "tlog", "gcs", "replay", "preflight")
#: the team record's keys a one-vs-one result carries beside its own (docs/teams.md, "Result JSON")
TEAM_KEYS = (
    "policy",
    "captures",
    "breaches",
    "timeouts",
    "lost",
    "guaranteed_captures",
    "players",
    "switches",
)


@dataclass(slots=True)
class GameResult:
    """The outcome of one game (docs/runner.md, "Result JSON"); JSON only through :meth:`to_json`."""

    R_m: float  # the hemisphere's radius (JSON key "R")
    terminal_event: str
    first_order: FirstOrder
    scenario: dict[str, Any]  # the scenario as plain values (Scenario.to_json)
    lockstep: bool = False
    winner: str | None = None
    t_final_s: float | None = None
    l_d_over_R: float | None = None
    l_s_over_R: float | None = None
    defender_final_pos_g_m: Vec3 | None = None  # JSON key "defender_final_g_m"
    intruder_final_pos_g_m: Vec3 | None = None  # JSON key "intruder_final_g_m"
    defender_base: BaseRecord | None = None
    error: str | None = None
    loop: LoopSummary = field(default_factory=LoopSummary)
    events: list[GameEvent] = field(default_factory=list)
    links: dict[str, LinkSummary] = field(default_factory=dict)
    # where it ran (set by whoever started it)
    defender_url: str | None = None
    intruder_url: str | None = None
    autopilot: dict[str, str] | None = None
    vehicles: dict[str, str] | None = None
    sim_args: dict[str, list[str]] | None = None
    # what rode along on the links (docs/logs-and-gcs.md): the .tlog written, the ground-station router
    tlog: dict[str, Any] | None = None
    gcs: dict[str, Any] | None = None
    # a game replayed from a .tlog: where it came from and how it was read (perimeter_mav.replay)
    replay: dict[str, Any] | None = None
    # the game as a team game of one defender and one intruder (a game on vehicles): its record
    team: TeamResult | None = None
    # the preflight before arming (perimeter_mav.runner.preflight): {"ok": ..., "checks": [...]}
    preflight: dict[str, Any] | None = None

    @property
    def finished(self) -> bool:
        """Whether the game reached a terminal event of its own (not aborted, lost, interrupted)."""
        return self.error is None

    def event_times(self, text: str) -> list[float]:
        """The times of the events whose text is exactly ``text``."""
        return [e.t_s for e in self.events if e.text == text]

    def to_json(self) -> dict[str, Any]:
        """The result JSON, with the keys docs/runner.md documents (unset optional keys left out)."""
        out: dict[str, Any] = {
            "scenario": self.scenario,
            "lockstep": self.lockstep,
            "R": self.R_m,
            "loop": asdict(self.loop),
            "first_order": asdict(self.first_order),
            "winner": self.winner,
            "terminal_event": self.terminal_event,
            "t_final_s": self.t_final_s,
            "l_d_over_R": self.l_d_over_R,
            "l_s_over_R": self.l_s_over_R,
        }
        for key, v in (
            ("defender_final_g_m", self.defender_final_pos_g_m),
            ("intruder_final_g_m", self.intruder_final_pos_g_m),
        ):
            if v is not None:
                out[key] = list(v)
        if self.defender_base is not None:
            out["defender_base"] = {
                "t_s": self.defender_base.t_s,
                "defender_g_m": list(self.defender_base.defender_pos_g_m),
                "intruder_g_m": list(self.defender_base.intruder_pos_g_m),
            }
        if self.error is not None:
            out["error"] = self.error
        out["links"] = {role: asdict(s) for role, s in self.links.items()}
        out["events"] = [e.to_json() for e in self.events]
        for key in (
            "defender_url",
            "intruder_url",
            "autopilot",
            "vehicles",
            "sim_args",
            "tlog",
            "gcs",
            "replay",
            "preflight",
        ):
            v = getattr(self, key)
            if v is not None:
                out[key] = v
        if self.team is not None:
            self._add_team(out, self.team)
        return out

    @staticmethod
    def _add_team(out: dict[str, Any], team: TeamResult) -> None:
        """The team record's keys beside the one-vs-one ones; ``first_order`` gains the team command's."""
        own = team.to_json()
        for key in TEAM_KEYS:
            if key in own:
                out[key] = own[key]
        fo = own.get("first_order")
        if fo is not None:
            out["first_order"] = {
                **out["first_order"],
                **{k: v for k, v in fo.items() if k not in ("scenario", "events")},
            }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> GameResult:
        """Read a result JSON back (as :meth:`to_json` wrote it)."""
        base = data.get("defender_base")
        return cls(
            R_m=float(data["R"]),
            terminal_event=str(data["terminal_event"]),
            first_order=FirstOrder(**{k: data["first_order"].get(k) for k in FIRST_ORDER_KEYS}),
            scenario=dict(data.get("scenario") or {}),
            lockstep=bool(data.get("lockstep", False)),
            winner=data.get("winner"),
            t_final_s=data.get("t_final_s"),
            l_d_over_R=data.get("l_d_over_R"),
            l_s_over_R=data.get("l_s_over_R"),
            defender_final_pos_g_m=_tuple3(data.get("defender_final_g_m")),
            intruder_final_pos_g_m=_tuple3(data.get("intruder_final_g_m")),
            defender_base=None
            if base is None
            else BaseRecord(float(base["t_s"]), _tuple3(base["defender_g_m"]), _tuple3(base["intruder_g_m"])),  # type: ignore[arg-type]
            error=data.get("error"),
            loop=LoopSummary(**data.get("loop", {})),
            events=[
                GameEvent(float(e["t_s"]), str(e["text"]), e.get("level", "info"))
                for e in data.get("events", [])
            ],
            links={role: LinkSummary(**s) for role, s in (data.get("links") or {}).items()},
            defender_url=data.get("defender_url"),
            intruder_url=data.get("intruder_url"),
            autopilot=data.get("autopilot"),
            vehicles=data.get("vehicles"),
            sim_args=data.get("sim_args"),
            tlog=data.get("tlog"),
            gcs=data.get("gcs"),
            preflight=data.get("preflight"),
            replay=data.get("replay"),
            team=_team_of(data),
        )


def _team_of(data: dict[str, Any]) -> TeamResult | None:
    """The team record inside a one-vs-one result JSON (None: a result written before teams)."""
    if "players" not in data:
        return None
    fo = data.get("first_order") or {}
    team = {**data, "scenario": {}, "first_order": {**fo, "scenario": {}} if "players" in fo else None}
    return TeamResult.from_json(team)


def _tuple3(v: Any) -> Vec3 | None:
    if v is None:
        return None
    x, y, z = (float(c) for c in v)
    return (x, y, z)


def terminal_positions(rec: TerminalRecord) -> tuple[Vec3, Vec3]:
    """The two positions of a terminal record as plain tuples."""
    d, a = _vec(rec.defender_pos_g_m), _vec(rec.intruder_pos_g_m)
    assert d is not None and a is not None
    return d, a


# ------------------------------------------------------------------ teams (docs/teams.md, "Result JSON")
@dataclass(frozen=True, slots=True)
class PlayerRecord:
    """One player of a team game and how its game ended.

    Intruders: ``terminal_event`` is its own ("capture", "breach", "timeout"; "defender_base" in a
    one-vs-one game read that way) and ``t_s`` when it left the game. Defenders play to the end: theirs is
    the game's terminal event and end.
    """

    name: str
    role: str  # "defender" | "intruder"
    start_g_m: Vec3
    speed_mps: float
    terminal_event: str
    t_s: float
    strategy: str = ""
    vehicle: str | None = None  # "quad" | "rover"
    final_g_m: Vec3 | None = None  # where it left the game (intruders) or was at the end
    captured_by: str | None = None  # intruder: its capturer
    captured: tuple[str, ...] = ()  # defender: the intruders it captured
    played_against: tuple[str, ...] = ()  # intruder: the defenders it played, in order (the threat rule)
    guaranteed: bool | None = None  # intruder: in a winning pair of the matching at t = 0
    l_d_over_R: float | None = None  # intruder that breached: central angle to its opponent, over R
    note: str | None = None  # intruder: why it was captured beyond the guarantee, or escaped it

    def to_json(self) -> dict[str, Any]:
        """The player's JSON object (unset optional keys left out)."""
        out: dict[str, Any] = {
            "name": self.name,
            "role": self.role,
            "start_g_m": list(self.start_g_m),
            "speed_mps": self.speed_mps,
            "terminal_event": self.terminal_event,
            "t_s": self.t_s,
            "strategy": self.strategy,
        }
        for key in ("vehicle", "captured_by", "guaranteed", "l_d_over_R", "note"):
            v = getattr(self, key)
            if v is not None:
                out[key] = v
        if self.final_g_m is not None:
            out["final_g_m"] = list(self.final_g_m)
        if self.role == "defender":
            out["captured"] = list(self.captured)
        else:
            out["played_against"] = list(self.played_against)
        return out

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> PlayerRecord:
        """Read a player object back."""
        return cls(
            name=str(d["name"]),
            role=str(d["role"]),
            start_g_m=_tuple3(d["start_g_m"]),  # type: ignore[arg-type]
            speed_mps=float(d["speed_mps"]),
            terminal_event=str(d["terminal_event"]),
            t_s=float(d["t_s"]),
            strategy=str(d.get("strategy", "")),
            vehicle=d.get("vehicle"),
            final_g_m=_tuple3(d.get("final_g_m")),
            captured_by=d.get("captured_by"),
            captured=tuple(d.get("captured", ())),
            played_against=tuple(d.get("played_against", ())),
            guaranteed=d.get("guaranteed"),
            l_d_over_R=d.get("l_d_over_R"),
            note=d.get("note"),
        )


@dataclass(frozen=True, slots=True)
class SwitchRecord:
    """An assignment switch: a defender's change of intruder, and why (perimeter_mav.game.assignment)."""

    t_s: float
    defender: str
    from_intruder: str | None
    to_intruder: str | None
    reason: str  # start, target_out, captures_more, pair_lost, covered, idle
    detail: str = ""

    def to_json(self) -> dict[str, Any]:
        """``{"t_s", "defender", "from", "to", "reason", "detail"}``."""
        return {
            "t_s": round(self.t_s, 6),
            "defender": self.defender,
            "from": self.from_intruder,
            "to": self.to_intruder,
            "reason": self.reason,
            "detail": self.detail,
        }


@dataclass(frozen=True, slots=True)
class TeamResult:
    """The outcome of one team game (docs/teams.md, "Result JSON"); JSON only through :meth:`to_json`.

    ``perimeter-mav team`` fills it from the first-order team game; a runner that plays the team on
    vehicles fills the same record and sets ``first_order`` to that command's result for the scenario,
    with its ``loop``, ``links`` and ``error`` (``dataclasses.replace``: the record is frozen).
    """

    policy: str
    captures: int
    breaches: int
    guaranteed_captures: int  # the matching's defender-winning pairs at t = 0: the captures it guarantees
    players: tuple[PlayerRecord, ...]
    R_m: float
    terminal_event: str
    t_final_s: float
    scenario: dict[str, Any]  # TeamScenario.to_json
    timeouts: int = 0
    events: tuple[GameEvent, ...] = ()
    switches: tuple[SwitchRecord, ...] = ()
    winner: str | None = None  # one defender against one intruder: the one-vs-one result's
    l_d_over_R: float | None = None
    l_s_over_R: float | None = None
    first_order: TeamResult | None = None
    loop: LoopSummary | None = None
    links: dict[str, LinkSummary] = field(default_factory=dict)
    error: str | None = None
    lost: int = 0  # players whose vehicles left the game (lost, disarmed, taken over): neither scored
    closest_defenders_m: float | None = None  # on vehicles: the closest two defenders came in the game
    #: where it ran (set by whoever started it): ``urls``, ``autopilot``, ``vehicles``, ``tlog``, ``gcs``
    where: dict[str, Any] = field(default_factory=dict)

    def player(self, name: str) -> PlayerRecord:
        """The player of that name."""
        for p in self.players:
            if p.name == name:
                return p
        raise KeyError(name)

    def to_json(self) -> dict[str, Any]:
        """The result JSON (unset optional keys left out)."""
        out: dict[str, Any] = {
            "policy": self.policy,
            "captures": self.captures,
            "breaches": self.breaches,
            "timeouts": self.timeouts,
            "guaranteed_captures": self.guaranteed_captures,
            "R": self.R_m,
            "terminal_event": self.terminal_event,
            "t_final_s": self.t_final_s,
            "players": [p.to_json() for p in self.players],
        }
        out["lost"] = self.lost
        for key in ("winner", "l_d_over_R", "l_s_over_R", "error", "closest_defenders_m"):
            v = getattr(self, key)
            if v is not None:
                out[key] = v
        if self.first_order is not None:
            out["first_order"] = self.first_order.to_json()
        if self.loop is not None:
            out["loop"] = asdict(self.loop)
        if self.links:
            out["links"] = {name: asdict(s) for name, s in self.links.items()}
        out.update(self.where)
        out["scenario"] = self.scenario
        out["switches"] = [s.to_json() for s in self.switches]
        out["events"] = [e.to_json() for e in self.events]
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> TeamResult:
        """Read a result JSON back (as :meth:`to_json` wrote it)."""
        fo = data.get("first_order")
        return cls(
            policy=str(data["policy"]),
            captures=int(data["captures"]),
            breaches=int(data["breaches"]),
            guaranteed_captures=int(data["guaranteed_captures"]),
            players=tuple(PlayerRecord.from_json(p) for p in data["players"]),
            R_m=float(data["R"]),
            terminal_event=str(data["terminal_event"]),
            t_final_s=float(data["t_final_s"]),
            scenario=dict(data.get("scenario") or {}),
            timeouts=int(data.get("timeouts", 0)),
            events=tuple(
                GameEvent(float(e["t_s"]), str(e["text"]), e.get("level", "info"))
                for e in data.get("events", [])
            ),
            switches=tuple(
                SwitchRecord(
                    float(s["t_s"]),
                    str(s["defender"]),
                    s.get("from"),
                    s.get("to"),
                    str(s["reason"]),
                    str(s.get("detail", "")),
                )
                for s in data.get("switches", [])
            ),
            winner=data.get("winner"),
            l_d_over_R=data.get("l_d_over_R"),
            l_s_over_R=data.get("l_s_over_R"),
            first_order=None if fo is None else cls.from_json(fo),
            loop=None if data.get("loop") is None else LoopSummary(**data["loop"]),
            links={name: LinkSummary(**s) for name, s in (data.get("links") or {}).items()},
            error=data.get("error"),
            lost=int(data.get("lost", 0)),
            closest_defenders_m=data.get("closest_defenders_m"),
            where={k: data[k] for k in WHERE_KEYS if k in data},
        )


@dataclass(frozen=True, slots=True)
class TeamTickRecord:
    """One tick of a team game, game frame G: what a team recorder draws (first order or vehicles alike)."""

    t_s: float
    tick: int
    defender_pos_g_m: FloatArray  # (N, 3)
    intruder_pos_g_m: FloatArray  # (M, 3); an intruder out of the game where it left
    intruder_active: NDArray[np.bool_]  # (M,)
    intruder_event: tuple[str, ...]  # (M,) "" while in the game, else its event ("capture", "breach", ...)
    target: tuple[int | None, ...]  # each defender's intruder (the assignment)
    breaching_rad: FloatArray  # (N,) azimuth of the optimal breaching point of each defender's pair (NaN)
    captures: int = 0  # so far
    breaches: int = 0
