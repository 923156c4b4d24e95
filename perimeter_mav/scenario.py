"""Scenarios: one game's parameters, in TOML, validated on load.

Every key is documented in ``mission/demo.toml``. A bad key or value is one :class:`ScenarioError` naming
the key, the value and what is accepted. Lengths m, speeds m/s, angles rad, rates Hz.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.closedloop import MAX_DELAY_S, MAX_LAG_S, ClosedLoopModel
from perimeter_mav.strategy import strategy_names


class ScenarioError(ValueError):
    """A scenario key or value that cannot be used."""


@dataclass(frozen=True, slots=True)
class Scenario:
    """One game over MAVLink (see ``mission/demo.toml`` for every key)."""

    name: str = "game"
    R_m: float = 10.0
    psi0_rad: float = 0.9
    phi0_rad: float = 0.3 * math.pi
    r0_m: float = 20.0
    nu: float = 1.0
    defender_strategy: str = "optimal"
    intruder_strategy: str = "optimal"
    defender_speed_mps: float = 0.8
    intruder_speed_mps: float = 0.8
    dl_m: float = 0.72
    dl_prime_m: float = 0.72
    command_mode: Literal["carrot", "velocity"] = "velocity"
    defender_step: Literal["eq9", "arc"] = "eq9"
    loop_rate_hz: float = 20.0
    capture_radius_m: float = 0.5
    base_tolerance_m: float = 0.25
    terminal: Literal["outcome", "defender_base"] = "outcome"
    l_s_event: Literal["defender_base", "capture"] = "defender_base"
    max_game_time_s: float = 300.0
    intruder_vehicle: Literal["rover", "quad"] = "rover"
    intruder_altitude_m: float = 1.0
    approach_m: float = 2.0  # a ground intruder lines up this far behind its start point (0: it does not)
    takeoff_altitude_m: float = 3.0
    start_tolerance_m: float = 0.3
    start_timeout_s: float = 120.0
    center: tuple[float, float, float] = (-35.363261, 149.165230, 584.0)  # lat deg, lon deg, alt m AMSL
    fence_radius_m: float | None = None  # default 4 R (+ 5 m)
    fence_altitude_m: float | None = None  # default R + 5 m
    fence_action: Literal["land", "rtl", "hold"] = "land"  # what the autopilot's own fence does on a breach
    setpoint_frame: Literal["local", "global"] = "local"
    limit_speed: bool = True  # carrot mode: cap the vehicles' speed parameters at the players' speeds
    ready_timeout_s: float = 120.0  # how long to wait for the autopilots to be ready to arm
    gcs_failsafe: Literal["off", "land", "rtl"] = "off"  # the autopilots' own link-loss failsafe for the game
    # a team game on vehicles: what a vehicle that is lost, disarms or is taken over does to the game
    # ("continue": it leaves the game, its pairs re-assigned; "abort": the game ends), and how far apart
    # the defenders keep (runner.separation)
    on_vehicle_lost: Literal["continue", "abort"] = "continue"
    separation_m: float = 2.0
    # the defender's identified closed loop (perimeter-mav identify), which the "predictive" strategy plans on
    model_lag_s: float = 0.0
    model_delay_s: float = 0.0
    model_accel_max_mps2: float | None = None  # None: no acceleration limit
    model_jerk_max_mps3: float | None = None  # None: no jerk limit
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def fence_radius(self) -> float:
        """Horizontal fence radius about the centre actually used."""
        return (
            self.fence_radius_m if self.fence_radius_m is not None else max(4.0 * self.R_m, self.r0_m) + 5.0
        )

    @property
    def fence_altitude(self) -> float:
        """Maximum altitude above the centre actually used."""
        return self.fence_altitude_m if self.fence_altitude_m is not None else self.R_m + 5.0

    @property
    def defender_model(self) -> ClosedLoopModel:
        """The defender's closed-loop model (``[defender] model_*``; the point particle by default)."""
        return ClosedLoopModel(
            lag_s=float(self.model_lag_s),
            delay_s=float(self.model_delay_s),
            accel_max_mps2=None if self.model_accel_max_mps2 is None else float(self.model_accel_max_mps2),
            jerk_max_mps3=None if self.model_jerk_max_mps3 is None else float(self.model_jerk_max_mps3),
        )

    def with_defender_model(self, model: ClosedLoopModel) -> Scenario:
        """The same scenario with the defender's model replaced (e.g. from an identify JSON)."""
        return replace(
            self,
            model_lag_s=model.lag_s,
            model_delay_s=model.delay_s,
            model_accel_max_mps2=model.accel_max_mps2,
            model_jerk_max_mps3=model.jerk_max_mps3,
        )

    @property
    def dt_s(self) -> float:
        """Loop period."""
        return 1.0 / self.loop_rate_hz

    def start_points_g_m(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Game-frame start points from z0 and R (the defender at azimuth 0; a quadrotor intruder aloft)."""
        d0 = self.R_m * np.array([math.cos(self.phi0_rad), 0.0, math.sin(self.phi0_rad)])
        a0 = self.r0_m * np.array([math.cos(self.psi0_rad), math.sin(self.psi0_rad), 0.0])
        if self.intruder_vehicle == "quad":
            a0[2] = self.intruder_altitude_m
        return d0, a0

    def to_json(self) -> dict[str, Any]:
        """The scenario as plain JSON values (field names as keys)."""
        d = asdict(self)
        d.pop("extra", None)
        d["center"] = list(self.center)
        return d


# TOML layout: table -> key -> field name
_LAYOUT: dict[str, dict[str, str]] = {
    "": {"name": "name"},
    "game": {
        "R_m": "R_m",
        "psi0_rad": "psi0_rad",
        "phi0_rad": "phi0_rad",
        "r0_m": "r0_m",
        "nu": "nu",
        "terminal": "terminal",
        "l_s_event": "l_s_event",
        "capture_radius_m": "capture_radius_m",
        "base_tolerance_m": "base_tolerance_m",
        "max_game_time_s": "max_game_time_s",
    },
    "defender": {
        "strategy": "defender_strategy",
        "speed_mps": "defender_speed_mps",
        "segment_m": "dl_m",
        "step": "defender_step",
        "takeoff_altitude_m": "takeoff_altitude_m",
        "model_lag_s": "model_lag_s",
        "model_delay_s": "model_delay_s",
        "model_accel_max_mps2": "model_accel_max_mps2",
        "model_jerk_max_mps3": "model_jerk_max_mps3",
    },
    "intruder": {
        "strategy": "intruder_strategy",
        "speed_mps": "intruder_speed_mps",
        "segment_m": "dl_prime_m",
        "vehicle": "intruder_vehicle",
        "altitude_m": "intruder_altitude_m",
        "approach_m": "approach_m",
    },
    "control": {
        "mode": "command_mode",
        "rate_hz": "loop_rate_hz",
        "start_tolerance_m": "start_tolerance_m",
        "start_timeout_s": "start_timeout_s",
        "setpoint_frame": "setpoint_frame",
        "limit_speed": "limit_speed",
        "ready_timeout_s": "ready_timeout_s",
        "gcs_failsafe": "gcs_failsafe",
        "on_vehicle_lost": "on_vehicle_lost",
        "separation_m": "separation_m",
    },
    "site": {
        "center": "center",
        "fence_radius_m": "fence_radius_m",
        "fence_altitude_m": "fence_altitude_m",
        "fence_action": "fence_action",
    },
}
#: the tables of a team scenario (perimeter_mav.team_scenario); a one-vs-one file has none of them
TEAM_TABLES = ("defenders", "intruders", "teams", "assignment")
_CHOICES = {
    "command_mode": ("carrot", "velocity"),
    "defender_step": ("eq9", "arc"),
    "terminal": ("outcome", "defender_base"),
    "l_s_event": ("defender_base", "capture"),
    "intruder_vehicle": ("rover", "quad"),
    "setpoint_frame": ("local", "global"),
    "gcs_failsafe": ("off", "land", "rtl"),
    "on_vehicle_lost": ("continue", "abort"),
    "fence_action": ("land", "rtl", "hold"),
}


def _err(key: str, value: object, accepted: str) -> ScenarioError:
    return ScenarioError(f"scenario key {key} = {value!r} is not accepted: {accepted}")


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


_POSITIVE = (
    "R_m",
    "r0_m",
    "defender_speed_mps",
    "intruder_speed_mps",
    "dl_m",
    "dl_prime_m",
    "loop_rate_hz",
    "max_game_time_s",
    "takeoff_altitude_m",
    "start_tolerance_m",
    "start_timeout_s",
    "base_tolerance_m",
    "intruder_altitude_m",
    "ready_timeout_s",
)


def _keys() -> dict[str, str]:
    """Field name -> its TOML key (``table.key``)."""
    return {
        field: f"{table}.{key}" if table else key for table, m in _LAYOUT.items() for key, field in m.items()
    }


def validate(s: Scenario) -> Scenario:
    """Check every field (type, finiteness, range); returns the scenario unchanged or raises ScenarioError.

    Each value is checked for its type before anything compares it, so a string or NaN where a number
    belongs is an error naming the key, never a TypeError or a silently accepted NaN.
    """
    keys = _keys()
    _check_numbers(s, keys)
    _check_game(s)
    _check_choices(s, keys)
    _check_model(s, keys)
    _check_site(s)
    return s


def _check_numbers(s: Scenario, keys: dict[str, str]) -> None:
    if not isinstance(s.name, str):
        raise _err("name", s.name, "a string")
    for name in _POSITIVE:
        v = getattr(s, name)
        if not _is_number(v) or not math.isfinite(v) or v <= 0:
            raise _err(keys.get(name, name), v, "a finite number > 0")
    if not _is_number(s.approach_m) or not math.isfinite(s.approach_m) or s.approach_m < 0:
        raise _err("intruder.approach_m", s.approach_m, "a finite number >= 0")
    if not _is_number(s.separation_m) or not math.isfinite(s.separation_m) or s.separation_m < 0:
        raise _err(
            "control.separation_m", s.separation_m, "a finite number >= 0 (metres; 0: no separation rule)"
        )
    for name in ("psi0_rad", "phi0_rad", "capture_radius_m"):
        v = getattr(s, name)
        if not _is_number(v) or not math.isfinite(v):
            raise _err(keys.get(name, name), v, "a finite number")
    for name in ("fence_radius_m", "fence_altitude_m"):
        v = getattr(s, name)
        if v is not None and (not _is_number(v) or not math.isfinite(v) or v <= 0):
            raise _err(keys[name], v, "a finite number > 0 (or leave it out for the default)")


def _check_game(s: Scenario) -> None:
    if not 0 <= s.phi0_rad <= math.pi / 2:
        raise _err("game.phi0_rad", s.phi0_rad, "in [0, pi/2]")
    if s.r0_m <= s.R_m:
        raise _err("game.r0_m", s.r0_m, f"> R_m = {s.R_m}")
    if not _is_number(s.nu) or not 0 < s.nu <= 1:
        raise _err("game.nu", s.nu, "a number in (0, 1]")
    if s.capture_radius_m < 0:
        raise _err("game.capture_radius_m", s.capture_radius_m, ">= 0")
    if s.dl_m > 2 * s.R_m:
        raise _err("defender.segment_m", s.dl_m, f"<= 2 R_m = {2 * s.R_m}")


def _check_choices(s: Scenario, keys: dict[str, str]) -> None:
    for name, choices in _CHOICES.items():
        v = getattr(s, name)
        if not isinstance(v, str) or v not in choices:
            raise _err(keys.get(name, name), v, "one of " + ", ".join(repr(c) for c in choices))
    for role, name in (("defender", s.defender_strategy), ("intruder", s.intruder_strategy)):
        names = strategy_names(role)  # type: ignore[arg-type]
        if not isinstance(name, str) or name not in names:
            raise _err(f"{role}.strategy", name, "one of " + ", ".join(repr(n) for n in names))


def _check_model(s: Scenario, keys: dict[str, str]) -> None:
    for name, hi in (("model_lag_s", MAX_LAG_S), ("model_delay_s", MAX_DELAY_S)):
        v = getattr(s, name)
        if not _is_number(v) or not math.isfinite(v) or not 0 <= v <= hi:
            raise _err(keys[name], v, f"a finite number in [0, {hi:g}] (seconds)")
    for name, hi in (("model_accel_max_mps2", 1e3), ("model_jerk_max_mps3", 1e5)):
        v = getattr(s, name)
        if v is not None and (not _is_number(v) or not math.isfinite(v) or not 1e-3 <= v <= hi):
            raise _err(keys[name], v, f"a finite number in [0.001, {hi:g}] (or leave it out: no limit)")
    if not isinstance(s.limit_speed, bool):
        raise _err("control.limit_speed", s.limit_speed, "true or false")


def _check_site(s: Scenario) -> None:
    if not (
        isinstance(s.center, tuple)
        and len(s.center) == 3
        and all(_is_number(c) and math.isfinite(c) for c in s.center)
    ):
        raise _err("site.center", s.center, "[lat_deg, lon_deg, alt_m], three finite numbers")
    if not (-90 <= s.center[0] <= 90 and -180 <= s.center[1] <= 180):
        raise _err("site.center", s.center, "latitude in [-90, 90], longitude in [-180, 180]")
    if s.fence_radius <= s.r0_m:
        raise _err("site.fence_radius_m", s.fence_radius_m, f"> r0_m = {s.r0_m} (the intruder starts inside)")
    if s.fence_altitude <= s.R_m:
        raise _err("site.fence_altitude_m", s.fence_altitude_m, f"> R_m = {s.R_m}")


def from_mapping(data: dict[str, Any], *, source: str = "<scenario>") -> Scenario:
    """Build and validate a scenario from a TOML-shaped mapping."""
    kwargs: dict[str, Any] = {}
    valid_fields = {f.name for f in fields(Scenario)}
    team = sorted(k for k in TEAM_TABLES if k in data)
    if team:
        raise ScenarioError(
            f"{source}: [{team[0]}] makes this a team scenario: play it with `perimeter-mav team` "
            "(perimeter_mav.team_scenario.load_team_scenario)"
        )
    for key, value in data.items():
        if isinstance(value, dict):
            table = _LAYOUT.get(key)
            if table is None or key == "":
                raise ScenarioError(
                    f"{source}: unknown table [{key}]; accepted: " + ", ".join(k for k in _LAYOUT if k)
                )
            for sub, v in value.items():
                if key == "game" and sub == "z0":
                    if not (isinstance(v, list) and len(v) == 3):
                        raise ScenarioError(f"{source}: {_err('game.z0', v, '[psi_rad, phi_rad, r_m]')}")
                    kwargs["psi0_rad"], kwargs["phi0_rad"], kwargs["r0_m"] = v
                    continue
                if key == "game" and sub == "r0_over_R":
                    kwargs["_r0_over_R"] = v
                    continue
                if sub not in table:
                    raise ScenarioError(
                        f"{source}: unknown key {key}.{sub}; accepted: " + ", ".join(sorted(table))
                    )
                kwargs[table[sub]] = v
        else:
            if key not in _LAYOUT[""]:
                raise ScenarioError(
                    f"{source}: unknown key {key!r}; accepted top-level: name, and tables "
                    + ", ".join(f"[{k}]" for k in _LAYOUT if k)
                )
            kwargs[_LAYOUT[""][key]] = value
    ratio = kwargs.pop("_r0_over_R", None)
    if "center" in kwargs:
        kwargs["center"] = tuple(kwargs["center"]) if isinstance(kwargs["center"], list) else kwargs["center"]
    assert set(kwargs) <= valid_fields
    scenario = Scenario(**kwargs)
    try:
        if ratio is not None:
            if not _is_number(ratio) or not ratio > 1 or not math.isfinite(ratio):
                raise _err("game.r0_over_R", ratio, "a finite number > 1")
            if _is_number(scenario.R_m):  # else validate() names R_m
                scenario = replace(scenario, r0_m=float(ratio) * scenario.R_m)
        return validate(scenario)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


def read_toml(path: str | Path, what: str = "scenario") -> dict[str, Any]:
    """A TOML file as a mapping; a file that is missing, unreadable or not TOML is one ScenarioError."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(f"{what} file {str(p)!r} does not exist") from None
    except IsADirectoryError:
        raise ScenarioError(f"{what} {str(p)!r} is a directory; give a .toml file") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{what} file {str(p)!r} is not UTF-8 text ({exc.reason} at byte {exc.start})"
        ) from None
    except OSError as exc:
        raise ScenarioError(f"{what} file {str(p)!r} cannot be read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{what} file {str(p)!r} is not valid TOML: {exc}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario TOML file (one defender against one intruder)."""
    return from_mapping(read_toml(path), source=str(Path(path)))
