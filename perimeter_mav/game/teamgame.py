"""The first-order team game: N defenders on the hemisphere against M intruders on the ground (docs/teams.md).

Point particles under perfect control, each at its own speed, as in :mod:`perimeter_mav.game.pointgame`.
Every tick of ``dt``:

1. the pairwise payoff of every (defender, intruder) pair (:func:`perimeter_mav.game.payoff.pair_payoffs`);
2. the assignment policy says which intruder each defender plays (:mod:`perimeter_mav.game.assignment`);
3. each intruder picks its opponent, the defender that threatens it most
   (:func:`perimeter_mav.game.payoff.most_threatening`);
4. every defender aims by its strategy against its intruder, every intruder by its strategy against its
   opponent, and all move one step (:mod:`perimeter_mav.game.motion`); the step is cut at its first
   event, so every event's instant and positions are exact.

Events: ``breach`` (an intruder reaches the perimeter: it scores and leaves), ``capture`` (a defender on the
base at an intruder's azimuth, the one-vs-one rule, for a pair in the solver's domain: the intruder leaves;
the defender plays on), ``defender_base`` (a defender first reaches the base; terminal only with
``end_on_defender_base``, the one-vs-one comparative study's reading), ``timeout``. The game ends when
every intruder is out. Defenders never leave.

Two ways to play it, the same algorithm and arithmetic: :func:`play_team_game` steps each player through
the strategy objects and :mod:`~perimeter_mav.game.motion`, the arithmetic of :func:`~perimeter_mav.game.
pointgame.play_point_game` (one defender against one intruder gives that game's result bit for bit);
:func:`play_team_game_batch` steps all players in one compiled kernel (:mod:`perimeter_mav.game.
_team_kernels`), two to four times faster, the same game bit for bit (docs/teams.md, "Two paths").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from perimeter_mav.game import _team_kernels as K
from perimeter_mav.game.assignment import AssignmentPolicy, Switch, max_winning_matching
from perimeter_mav.game.dispersal import DEFAULT_HEDGE_MARGIN, DEFAULT_MARGIN_S
from perimeter_mav.game.errors import GameInputError
from perimeter_mav.game.motion import DefenderMotion, IntruderMotion, capture_fraction, may_capture
from perimeter_mav.game.payoff import THREAT_MARGIN, PairPayoff, pair_payoffs_checked, threats_array
from perimeter_mav.game.pointgame import AimPolicy, l_d_over_R, l_s_over_R

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: (player index, opponent index) -> a fresh aim policy of that player against that opponent
AimFactory = Callable[[int, int], AimPolicy]

RULE_OPTIMAL = K.RULE_OPTIMAL
RULE_AZIMUTH = K.RULE_AZIMUTH


def _array(name: str, value: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    a = np.array(value, dtype=np.float64)
    if a.shape != shape or not np.isfinite(a).all():
        raise GameInputError(name, np.asarray(value).tolist(), f"finite numbers of shape {shape}")
    return a


@dataclass(frozen=True, slots=True)
class TeamGameConfig:
    """Parameters of one first-order team game. Lengths m, speeds m/s, times s."""

    R: float
    defender_start_g_m: FloatArray  # (N, 3) on the hemisphere
    intruder_start_g_m: FloatArray  # (M, 3) on the ground outside it
    defender_speed_mps: FloatArray  # (N,)
    intruder_speed_mps: FloatArray  # (M,)
    nu: float | None = None  # the speed ratio every pair's strategies assume; None: each pair's v_A / v_D
    dt_s: float = 0.05
    capture_radius_m: float | None = None  # default: each defender's step v_D dt
    t_max_s: float | None = None  # default: a generous bound from the distances involved
    end_on_defender_base: bool = False  # one-vs-one only: the game ends when the defender reaches the base
    l_s_event: Literal["defender_base", "capture"] = "defender_base"  # one-vs-one: where l_s / R is taken
    threat_margin: float = THREAT_MARGIN  # the intruders' opponent hysteresis, in units of R / v_A

    def __post_init__(self) -> None:
        """Validate, naming the field; arrays are copied as float arrays."""
        if not (math.isfinite(self.R) and self.R > 0.0 and math.isfinite(self.dt_s) and self.dt_s > 0.0):
            raise GameInputError("R, dt_s", (self.R, self.dt_s), "finite numbers > 0")
        n = np.shape(self.defender_start_g_m)[0] if np.ndim(self.defender_start_g_m) == 2 else 0
        m = np.shape(self.intruder_start_g_m)[0] if np.ndim(self.intruder_start_g_m) == 2 else 0
        if n < 1 or m < 1:
            raise GameInputError("players", (n, m), "at least one defender and one intruder, (n, 3) arrays")
        for name, shape in (
            ("defender_start_g_m", (n, 3)),
            ("intruder_start_g_m", (m, 3)),
            ("defender_speed_mps", (n,)),
            ("intruder_speed_mps", (m,)),
        ):
            object.__setattr__(self, name, _array(name, getattr(self, name), shape))
        if not ((self.defender_speed_mps > 0).all() and (self.intruder_speed_mps > 0).all()):
            raise GameInputError("speed_mps", "<= 0", "> 0 for every player")
        r = np.hypot(self.intruder_start_g_m[:, 0], self.intruder_start_g_m[:, 1])
        if not (r > self.R).all():
            raise GameInputError("intruder_start_g_m", r.tolist(), f"every intruder outside R = {self.R!r}")
        if self.nu is not None and not (math.isfinite(self.nu) and 0.0 < self.nu <= 1.0):
            raise GameInputError("nu", self.nu, "in (0, 1], or None for each pair's v_A / v_D")
        if self.end_on_defender_base and (n, m) != (1, 1):
            raise GameInputError("end_on_defender_base", True, "one defender against one intruder only")
        if self.l_s_event not in ("defender_base", "capture"):
            raise GameInputError("l_s_event", self.l_s_event, "'defender_base' or 'capture'")

    @property
    def n_defenders(self) -> int:
        """N."""
        return int(self.defender_start_g_m.shape[0])

    @property
    def n_intruders(self) -> int:
        """M."""
        return int(self.intruder_start_g_m.shape[0])

    def pair_nu(self, i: int, k: int) -> float:
        """The speed ratio defender ``i`` and intruder ``k`` assume (may exceed 1: outside the domain)."""
        if self.nu is not None:
            return self.nu
        return float(self.intruder_speed_mps[k] / self.defender_speed_mps[i])

    @property
    def capture_m(self) -> FloatArray:
        """(N,) each defender's capture radius."""
        if self.capture_radius_m is not None:
            return np.full(self.n_defenders, float(self.capture_radius_m))
        out: FloatArray = self.defender_speed_mps * self.dt_s
        return out

    @property
    def t_limit_s(self) -> float:
        """The timeout actually used (the one-vs-one game's bound, over the slowest pairing)."""
        if self.t_max_s is not None:
            return self.t_max_s
        r = np.hypot(self.intruder_start_g_m[:, 0], self.intruder_start_g_m[:, 1])
        run = float(np.max((r - self.R) / self.intruder_speed_mps))
        path = run + 4.0 * math.pi * self.R / float(np.min(self.defender_speed_mps))
        return 4.0 * path + 10.0 * self.dt_s


@dataclass(frozen=True, slots=True)
class TeamEvent:
    """An event of the game with the positions of the two players it concerns at its instant."""

    t_s: float
    kind: str  # "capture", "breach", "defender_base", "timeout"
    intruder: int | None
    defender: int | None  # capture: the capturer; breach: the intruder's opponent; base: the defender
    defender_pos_g_m: FloatArray | None = None
    intruder_pos_g_m: FloatArray | None = None


@dataclass(frozen=True, slots=True)
class TimedSwitch:
    """An assignment switch at its tick."""

    t_s: float
    switch: Switch


@dataclass(frozen=True, slots=True)
class OpponentSwitch:
    """An intruder's change of opponent (the defender threatening it most)."""

    t_s: float
    intruder: int
    from_defender: int | None
    to_defender: int | None
    payoff_s: float  # the new opponent's payoff against it


@dataclass(frozen=True, slots=True)
class TeamTrajectories:
    """Every tick of the game (``record=True``)."""

    t_s: FloatArray  # (T,)
    defender_g_m: FloatArray  # (T, N, 3)
    intruder_g_m: FloatArray  # (T, M, 3): an intruder out of the game stays where it left
    intruder_active: BoolArray  # (T, M)
    target: NDArray[np.int64]  # (T, N) each defender's intruder during the step from this tick (-1: none)
    defender_aim_rad: FloatArray  # (T, N) its aim azimuth during that step (NaN: none, and at the end)
    breaching_rad: FloatArray  # (T, N) the optimal breaching point's azimuth of its pair (NaN: none)


@dataclass(frozen=True, slots=True)
class TeamGameResult:
    """The outcome of one first-order team game (indices: defenders 0..N-1, intruders 0..M-1)."""

    policy: str
    terminal_event: str  # the last intruder's event ("capture" or "breach"), "timeout" or "defender_base"
    t_final_s: float
    ticks: int
    captures: int
    breaches: int
    guaranteed_captures: int  # the maximum matching over the defender-winning pairs at t = 0
    guaranteed_pairs: tuple[tuple[int, int], ...]  # that matching, (defender, intruder)
    guaranteed_margin_s: tuple[float, ...]  # each of its pairs' margin -p at t = 0 (s)
    defender_final_g_m: FloatArray  # (N, 3)
    intruder_final_g_m: FloatArray  # (M, 3) where each left the game (or was at the end)
    intruder_event: tuple[str, ...]  # each intruder's: "capture", "breach", "timeout", "defender_base"
    intruder_t_s: tuple[float, ...]  # when it left the game (or the end)
    captured_by: tuple[int | None, ...]
    opponents: tuple[tuple[int, ...], ...]  # per intruder: the defenders it played against, in order
    winnable_s: tuple[float | None, ...]  # per intruder: the first tick some defender won its pair
    intruder_l_d_over_R: tuple[float | None, ...]  # at its breach: central angle to its opponent
    defender_base_s: tuple[float | None, ...]  # per defender: when it first reached the base
    events: tuple[TeamEvent, ...]
    switches: tuple[TimedSwitch, ...]
    opponent_switches: tuple[OpponentSwitch, ...]
    winner: str | None = None  # one defender against one intruder: play_point_game's winner
    l_d_over_R: float | None = None  # one-vs-one: play_point_game's metrics
    l_s_over_R: float | None = None
    trajectories: TeamTrajectories | None = field(default=None, repr=False)


@dataclass(slots=True)
class _State:
    """The game as it stands (mutable, private to one game)."""

    cfg: TeamGameConfig
    D: FloatArray
    A: FloatArray
    on: BoolArray
    based: BoolArray
    t: float = 0.0
    opp: tuple[int | None, ...] = ()
    opp_idx: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))  # opp as indices (-1)
    events: list[TeamEvent] = field(default_factory=list)
    event_of: list[str] = field(default_factory=list)
    t_of: list[float] = field(default_factory=list)
    captured_by: list[int | None] = field(default_factory=list)
    opponents: list[list[int]] = field(default_factory=list)
    winnable: list[float | None] = field(default_factory=list)
    l_d: list[float | None] = field(default_factory=list)
    base_s: list[float | None] = field(default_factory=list)
    switches: list[TimedSwitch] = field(default_factory=list)
    opp_switches: list[OpponentSwitch] = field(default_factory=list)
    open_winnable: int = 0  # intruders no defender has yet won a pair against


class _Stepper(Protocol):
    def step(
        self, st: _State, target: Sequence[int | None], pay: PairPayoff, t_limit: float
    ) -> tuple[float, str | None, int, int, FloatArray, FloatArray, FloatArray]:
        """``(f, event, first index, second index, D, A, aims)`` of one step (the module docstring)."""


class _ExactStepper:
    """Each player through its aim policy object and :mod:`perimeter_mav.game.motion` (play_point_game's)."""

    def __init__(self, cfg: TeamGameConfig, defender_aim: AimFactory, intruder_aim: AimFactory) -> None:
        self.cfg, self.defender_aim, self.intruder_aim = cfg, defender_aim, intruder_aim
        self._d: dict[tuple[int, int], AimPolicy] = {}
        self._a: dict[int, tuple[int, AimPolicy]] = {}  # intruder -> (opponent, its policy against it)

    def _intruder_policy(self, k: int, j: int) -> AimPolicy:
        got = self._a.get(k)
        if got is None or got[0] != j:  # a new opponent: a fresh policy (its dispersal side re-committed)
            got = self._a[k] = (j, self.intruder_aim(k, j))
        return got[1]

    def step(
        self, st: _State, target: Sequence[int | None], pay: PairPayoff, t_limit: float
    ) -> tuple[float, str | None, int, int, FloatArray, FloatArray, FloatArray]:
        cfg, R, dt = self.cfg, self.cfg.R, self.cfg.dt_s
        aims = np.full(cfg.n_defenders, math.nan)
        dms = []
        for i, k in enumerate(target):
            aim = None
            if k is not None:
                pol = self._d.get((i, k))
                if pol is None:
                    pol = self._d[(i, k)] = self.defender_aim(i, k)
                aim = pol.aim_azimuth(st.D[i], st.A[k])
            aims[i] = math.nan if aim is None else aim
            dms.append(DefenderMotion(R, float(cfg.defender_speed_mps[i]) * dt, "arc", st.D[i], aim))
        ims = []
        for k in range(cfg.n_intruders):
            j = st.opp[k]
            aim_a = None
            if st.on[k] and j is not None:
                aim_a = self._intruder_policy(k, j).aim_azimuth(st.D[j], st.A[k])
            ims.append(IntruderMotion(R, float(cfg.intruder_speed_mps[k]) * dt, st.A[k], aim_a))
        f, hit, i1, i2 = self._first_event(st, dms, ims, pay)
        if st.t + f * dt >= t_limit and (hit is None or st.t + f * dt > t_limit):
            f, hit, i1, i2 = (t_limit - st.t) / dt, "timeout", -1, -1
        D = np.array([dm.at(f) for dm in dms])
        A = np.array([im.at(f) for im in ims])
        return f, hit, i1, i2, D, A, aims

    def _first_event(
        self, st: _State, dms: list[DefenderMotion], ims: list[IntruderMotion], pay: PairPayoff
    ) -> tuple[float, str | None, int, int]:
        """Tie-break order: breach, capture, defender_base (play_point_game's), then lower indices."""
        R = self.cfg.R
        cands: list[tuple[float, int, int, int]] = []
        for k, im in enumerate(ims):
            frac = im.breach_fraction() if st.on[k] else None
            if frac is not None:
                cands.append((frac, 0, k, -1))
        dom = pay.in_domain
        c = self.cfg.capture_m
        for i, dm in enumerate(dms):
            if not may_capture(dm, R):
                continue
            for k, im in enumerate(ims):
                if st.on[k] and dom[i, k]:
                    frac = capture_fraction(dm, im, R, float(c[i]))
                    if frac is not None:
                        cands.append((frac, 1, k, i))
        for i, dm in enumerate(dms):
            frac = dm.base_fraction() if not st.based[i] else None
            if frac is not None:
                cands.append((frac, 2, i, -1))
        if not cands:
            return 1.0, None, -1, -1
        f, order, i1, i2 = min(cands)
        return f, ("breach", "capture", "defender_base")[order], i1, i2


_KERNEL_EVENTS = {
    K.EVENT_NONE: None,
    K.EVENT_BREACH: "breach",
    K.EVENT_CAPTURE: "capture",
    K.EVENT_BASE: "defender_base",
    K.EVENT_TIMEOUT: "timeout",
}


class _BatchStepper:
    """Every player in one compiled step (:func:`perimeter_mav.game._team_kernels.team_step`)."""

    def __init__(self, cfg: TeamGameConfig, defender_rules: ArrayLike, intruder_rules: ArrayLike) -> None:
        self.cfg = cfg
        self.drule = np.ascontiguousarray(defender_rules, dtype=np.int8)
        self.arule = np.ascontiguousarray(intruder_rules, dtype=np.int8)
        if self.drule.shape != (cfg.n_defenders,) or self.arule.shape != (cfg.n_intruders,):
            raise GameInputError("rules", (self.drule.shape, self.arule.shape), "one rule per player")
        self.side = np.zeros(cfg.n_intruders, np.int64)
        self.opp_prev = np.full(cfg.n_intruders, -1, np.int64)
        self.capture = cfg.capture_m
        self.margins = np.array([DEFAULT_HEDGE_MARGIN, DEFAULT_MARGIN_S])

    def step(
        self, st: _State, target: Sequence[int | None], pay: PairPayoff, t_limit: float
    ) -> tuple[float, str | None, int, int, FloatArray, FloatArray, FloatArray]:
        cfg = self.cfg
        tgt = np.array([-1 if k is None else k for k in target], np.int64)
        opp = st.opp_idx
        self.side[opp != self.opp_prev] = 0  # a new opponent: the side is committed afresh
        self.opp_prev = opp
        D, A, aims = np.empty_like(st.D), np.empty_like(st.A), np.empty(cfg.n_defenders)
        f, ev, i1, i2 = K.team_step(
            st.D,
            st.A,
            st.on,
            st.based,
            tgt,
            opp,
            self.drule,
            self.arule,
            pay.nu,
            pay.theta_rad,
            pay.solver_flag,
            cfg.defender_speed_mps,
            cfg.intruder_speed_mps,
            self.capture,
            cfg.R,
            cfg.dt_s,
            st.t,
            t_limit,
            self.margins,
            self.side,
            D,
            A,
            aims,
        )
        return float(f), _KERNEL_EVENTS[int(ev)], int(i1), int(i2), D, A, aims


def play_team_game(
    cfg: TeamGameConfig,
    policy: AssignmentPolicy,
    defender_aim: AimFactory,
    intruder_aim: AimFactory,
    *,
    record: bool = False,
) -> TeamGameResult:
    """Play one team game to its end through the players' aim policies (the exact path). Pure.

    ``defender_aim(i, k)``: a fresh aim policy of defender ``i`` against intruder ``k`` (e.g. a strategy of
    :mod:`perimeter_mav.strategy`); ``intruder_aim(k, j)`` likewise against defender ``j``. A defender keeps
    one policy per intruder it plays; an intruder gets a fresh one at each change of opponent.
    """
    return _play(cfg, policy, _ExactStepper(cfg, defender_aim, intruder_aim), record=record)


def play_team_game_batch(
    cfg: TeamGameConfig,
    policy: AssignmentPolicy,
    defender_rules: ArrayLike,
    intruder_rules: ArrayLike,
    *,
    record: bool = False,
) -> TeamGameResult:
    """Play one team game with every step compiled (the batch path; equal to :func:`play_team_game` to rounding).

    ``defender_rules`` (N,), ``intruder_rules`` (M,): :data:`RULE_OPTIMAL` (the optimal aim with the role's
    dispersal rule: strategies ``optimal``, and ``predictive`` in the first-order game) or
    :data:`RULE_AZIMUTH` (the intruder's own azimuth: ``baseline``, ``straight``).
    """
    return _play(cfg, policy, _BatchStepper(cfg, defender_rules, intruder_rules), record=record)


def _play(
    cfg: TeamGameConfig, policy: AssignmentPolicy, stepper: _Stepper, *, record: bool
) -> TeamGameResult:
    n, m = cfg.n_defenders, cfg.n_intruders
    st = _State(
        cfg,
        cfg.defender_start_g_m.copy(),
        cfg.intruder_start_g_m.copy(),
        np.ones(m, np.bool_),
        np.zeros(n, np.bool_),
        opp=(None,) * m,
        opp_idx=np.full(m, -1, np.int64),
        event_of=["timeout"] * m,
        t_of=[0.0] * m,
        captured_by=[None] * m,
        opponents=[[] for _ in range(m)],
        winnable=[None] * m,
        l_d=[None] * m,
        base_s=[None] * n,
        open_winnable=m,
    )
    d_on = np.ones(n, np.bool_)
    policy.reset()
    rec = _Recorder() if record else None
    terminal: str | None = None
    for i in range(n):
        if st.D[i, 2] <= 0.0:
            _on_base(st, i, 0 if m == 1 else None)
            if cfg.end_on_defender_base:
                terminal = "defender_base"
    t_limit = cfg.t_limit_s
    guaranteed: dict[int, int] | None = None
    margins: dict[int, float] = {}
    pay: PairPayoff | None = None
    ticks = 0
    while terminal is None:
        # the previous tick's payoff lends its arrays (read by nobody any more: one allocation a game)
        pay = pair_payoffs_checked(
            st.D, st.A, cfg.defender_speed_mps, cfg.intruder_speed_mps, cfg.R, cfg.nu, d_on, st.on, out=pay
        )
        asg = policy.assign(
            st.D,
            st.A,
            R=cfg.R,
            defender_speed_mps=cfg.defender_speed_mps,
            intruder_speed_mps=cfg.intruder_speed_mps,
            intruder_active=st.on,
            nu=cfg.nu,
            payoff=pay,
        )
        if guaranteed is None:
            guaranteed = max_winning_matching(pay)
            margins = {i: -float(pay.payoff_s[i, k]) for i, k in guaranteed.items()}
        st.switches += [TimedSwitch(st.t, s) for s in asg.switches]
        _update_opponents(st, pay)
        f, hit, i1, i2, D, A, aims = stepper.step(st, asg.target, pay, t_limit)
        if rec is not None:
            rec.tick(st, asg.target, aims, pay)
        st.D, st.A = D, A
        st.t += f * cfg.dt_s
        ticks += 1
        terminal = _apply(st, hit, i1, i2, asg.target)
    if rec is not None:
        rec.tick(st, [None] * n, np.full(n, math.nan), None)
    if guaranteed is None:  # over before its first step (a one-vs-one defender_base reading, on the base)
        pay = pair_payoffs_checked(
            st.D, st.A, cfg.defender_speed_mps, cfg.intruder_speed_mps, cfg.R, cfg.nu, d_on, st.on
        )
        guaranteed = max_winning_matching(pay)
        margins = {i: -float(pay.payoff_s[i, k]) for i, k in guaranteed.items()}
    return _result(cfg, policy.name, st, terminal, ticks, guaranteed, margins, rec)


def _update_opponents(st: _State, pay: PairPayoff) -> None:
    """Each intruder's opponent this tick, its changes logged; when a defender first wins its pair."""
    idx = threats_array(pay, st.opp_idx, st.cfg.threat_margin)
    changed = np.flatnonzero(idx != st.opp_idx)
    if changed.size:
        opp = tuple(None if j < 0 else j for j in idx.tolist())
        for k in changed.tolist():
            j = opp[k]
            if st.on[k]:
                p = float(pay.payoff_s[j, k]) if j is not None else math.nan
                st.opp_switches.append(OpponentSwitch(st.t, k, st.opp[k], j, p))
                if j is not None:
                    st.opponents[k].append(j)
        st.opp, st.opp_idx = opp, idx
    if st.open_winnable:
        for k in np.flatnonzero(pay.winning.any(axis=0)).tolist():
            if st.winnable[k] is None:
                st.winnable[k] = st.t
                st.open_winnable -= 1


def _on_base(st: _State, i: int, k: int | None) -> None:
    st.based[i] = True
    st.base_s[i] = st.t
    a = None if k is None else st.A[k].copy()
    st.events.append(TeamEvent(st.t, "defender_base", k, i, st.D[i].copy(), a))


def _apply(st: _State, hit: str | None, i1: int, i2: int, target: Sequence[int | None]) -> str | None:
    """Apply the step's event; the terminal event, or None to play on."""
    if hit is None:
        return None
    if hit == "timeout":
        for j in np.flatnonzero(st.on).tolist():
            st.event_of[j], st.t_of[j] = "timeout", st.t
        st.events.append(TeamEvent(st.t, "timeout", None, None))
        return "timeout"
    if hit == "defender_base":
        _on_base(st, i1, target[i1])
        if st.cfg.end_on_defender_base:
            for j in np.flatnonzero(st.on).tolist():
                st.event_of[j], st.t_of[j] = "defender_base", st.t
            return "defender_base"
        return None
    k = i1
    st.on[k] = False
    st.event_of[k], st.t_of[k] = hit, st.t
    if hit == "capture":
        st.captured_by[k] = i2
        st.events.append(TeamEvent(st.t, "capture", k, i2, st.D[i2].copy(), st.A[k].copy()))
        if not st.based[i2]:
            _on_base(st, i2, k)  # a capture happens on the base
    else:
        opp = st.opp[k]
        d = None if opp is None else st.D[opp].copy()
        if d is not None:
            st.l_d[k] = l_d_over_R(d, st.A[k])
        st.events.append(TeamEvent(st.t, "breach", k, opp, d, st.A[k].copy()))
    return hit if not st.on.any() else None


class _Recorder:
    """Every tick's state for :class:`TeamTrajectories`."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.D: list[FloatArray] = []
        self.A: list[FloatArray] = []
        self.on: list[BoolArray] = []
        self.target: list[list[int]] = []
        self.aim: list[FloatArray] = []
        self.breaching: list[FloatArray] = []

    def tick(
        self, st: _State, target: Sequence[int | None], aims: FloatArray, pay: PairPayoff | None
    ) -> None:
        self.t.append(st.t)
        self.D.append(st.D.copy())
        self.A.append(st.A.copy())
        self.on.append(st.on.copy())
        tgt = [-1 if k is None else k for k in target]
        self.target.append(tgt)
        self.aim.append(np.asarray(aims, dtype=float).copy())
        b = np.full(len(tgt), math.nan)
        if pay is not None:
            for i, k in enumerate(tgt):
                if k >= 0:
                    b[i] = pay.breaching_azimuth_rad[i, k]
        self.breaching.append(b)

    def arrays(self) -> TeamTrajectories:
        return TeamTrajectories(
            np.array(self.t),
            np.array(self.D),
            np.array(self.A),
            np.array(self.on),
            np.array(self.target, np.int64),
            np.array(self.aim),
            np.array(self.breaching),
        )


def _result(
    cfg: TeamGameConfig,
    policy: str,
    st: _State,
    terminal: str,
    ticks: int,
    guaranteed: dict[int, int],
    margins: dict[int, float],
    rec: _Recorder | None,
) -> TeamGameResult:
    winner = l_d = l_s = None
    if (cfg.n_defenders, cfg.n_intruders) == (1, 1):  # play_point_game's winner and metrics
        winner = {"breach": "intruder", "capture": "defender", "defender_base": "defender"}.get(terminal)
        l_d = st.l_d[0]
        if winner == "defender":
            l_s = _one_vs_one_l_s(cfg, st)
    return TeamGameResult(
        policy=policy,
        terminal_event=terminal,
        t_final_s=st.t,
        ticks=ticks,
        captures=st.event_of.count("capture"),
        breaches=st.event_of.count("breach"),
        guaranteed_captures=len(guaranteed),
        guaranteed_pairs=tuple(sorted(guaranteed.items())),
        guaranteed_margin_s=tuple(margins[i] for i in sorted(guaranteed)),
        defender_final_g_m=st.D.copy(),
        intruder_final_g_m=_exit_positions(st),
        intruder_event=tuple(st.event_of),
        intruder_t_s=tuple(st.t_of),
        captured_by=tuple(st.captured_by),
        opponents=tuple(tuple(o) for o in st.opponents),
        winnable_s=tuple(st.winnable),
        intruder_l_d_over_R=tuple(st.l_d),
        defender_base_s=tuple(st.base_s),
        events=tuple(st.events),
        switches=tuple(st.switches),
        opponent_switches=tuple(st.opp_switches),
        winner=winner,
        l_d_over_R=l_d,
        l_s_over_R=l_s,
        trajectories=None if rec is None else rec.arrays(),
    )


def _one_vs_one_l_s(cfg: TeamGameConfig, st: _State) -> float | None:
    """l_s / R of a one-vs-one game at its ``l_s_event`` (play_point_game's)."""
    for e in st.events:
        if e.kind == cfg.l_s_event and e.defender_pos_g_m is not None and e.intruder_pos_g_m is not None:
            return l_s_over_R(e.defender_pos_g_m, e.intruder_pos_g_m, cfg.R)
    return None


def _exit_positions(st: _State) -> FloatArray:
    out = st.A.copy()
    for e in st.events:
        if e.kind in ("capture", "breach") and e.intruder is not None and e.intruder_pos_g_m is not None:
            out[e.intruder] = e.intruder_pos_g_m
    return out
