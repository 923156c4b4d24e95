"""One full-stack game for the experiments: two ``perimeter-sim`` processes, lockstep, seeded variation.

One game is :func:`perimeter_mav.runner.demo.run_sim_game` with the run's variation: the defender's own
extra arguments (its airframe and autopilot parameters must not reach the rover) and seeded sensor noise on
the positions the runner observes (the links' ``sensor`` hook).

What varies per trial (``Variation``; all of it is off for trial-free runs and for the ``point`` model):

- hover error of the start point: the defender's start point is displaced on the hemisphere by
  ``N(0, hover_sigma_m)`` along each tangent axis, the intruder's on the ground by ``N(0, hover_sigma_m)``
  along each horizontal axis (through the scenario's ``z0``);
- sensor noise: white ``N(0, noise_sigma_m)`` per axis on every LOCAL_POSITION_NED position the runner
  receives from either vehicle;
- speed tolerance: each player's commanded speed is the nominal one times ``1 + N(0, speed_sigma)``,
  clipped to +-3 sigma, while the strategies keep assuming ``nu`` of the scenario;
- motor tolerances of the defender: rotor thrust coefficient times ``1 + N(0, thrust_sigma)`` and motor
  time constant times ``1 + N(0, motor_tau_sigma)`` (each clipped to +-3 sigma, rounded to float32), as
  perimeter-sim's ``--thrust-scale`` / ``--motor-tau-scale`` (or the same numbers in a lockstep reset).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from perimeter_mav.link.vehicle_link import LocalState
from perimeter_mav.records import GameResult, TickRecord
from perimeter_mav.runner.demo import run_sim_game
from perimeter_mav.runner.processes import SimPool
from perimeter_mav.scenario import Scenario, validate

# Start-procedure speed limits of the defender (ArduPilot names, cm/s). They only bind while the defender
# flies to its start point: in the game it is commanded at v_D <= 1 m/s, well below the defaults (5 m/s
# horizontal, 2.5 m/s up, 1.5 m/s down), and the acceleration limits are left alone.
FAST_START_PARAMS: tuple[str, ...] = ("WPNAV_SPEED=1000", "WPNAV_SPEED_UP=1000")


@dataclass(frozen=True, slots=True)
class VariationModel:
    """How much each seeded variation varies (standard deviations; see the module docstring)."""

    hover_sigma_m: float = 0.05
    noise_sigma_m: float = 0.02
    speed_sigma: float = 0.01
    thrust_sigma: float = 0.02
    motor_tau_sigma: float = 0.10


@dataclass(frozen=True, slots=True)
class Variation:
    """The variation drawn for one run (all zeros / ones: none)."""

    seed: int
    defender_tangent_m: tuple[float, float] = (0.0, 0.0)  # (along azimuth, along elevation)
    intruder_offset_m: tuple[float, float] = (0.0, 0.0)  # (radial, along azimuth)
    noise_sigma_m: float = 0.0
    defender_speed_factor: float = 1.0
    intruder_speed_factor: float = 1.0
    thrust_factor: float = 1.0
    motor_tau_factor: float = 1.0

    @property
    def active(self) -> bool:
        """Whether anything differs from the nominal run."""
        return self != Variation(self.seed)

    def flat(self) -> dict[str, float]:
        """The variation as flat result-table columns (``var_*``)."""
        d = asdict(self)
        d.pop("seed")
        out: dict[str, float] = {}
        for k, v in d.items():
            if isinstance(v, tuple):
                for i, x in enumerate(v):
                    out[f"var_{k}_{i}"] = float(x)
            else:
                out[f"var_{k}"] = float(v)
        return out


def draw_variation(seed: int, model: VariationModel | None) -> Variation:
    """The seeded variation of one run; ``model=None`` gives the nominal run."""
    if model is None:
        return Variation(seed)
    rng = np.random.default_rng(seed)

    def factor(sigma: float) -> float:
        # float32-representable: it reaches a reused vehicle as a float32 MAVLink parameter, and must be
        # the same number a fresh process gets on its command line (bit-for-bit reuse)
        return float(np.float32(1.0 + sigma * np.clip(rng.standard_normal(), -3.0, 3.0)))

    return Variation(
        seed=seed,
        defender_tangent_m=tuple(float(v) for v in rng.normal(0.0, model.hover_sigma_m, 2)),  # type: ignore[arg-type]
        intruder_offset_m=tuple(float(v) for v in rng.normal(0.0, model.hover_sigma_m, 2)),  # type: ignore[arg-type]
        noise_sigma_m=model.noise_sigma_m,
        defender_speed_factor=factor(model.speed_sigma),
        intruder_speed_factor=factor(model.speed_sigma),
        thrust_factor=factor(model.thrust_sigma),
        motor_tau_factor=factor(model.motor_tau_sigma),
    )


def apply_variation(s: Scenario, v: Variation) -> Scenario:
    """The scenario with the start-point hover error and the speed tolerances applied."""
    if not v.active:
        return s
    east_m, up_m = v.defender_tangent_m
    radial_m, side_m = v.intruder_offset_m
    R = s.R_m
    dpsi_d = east_m / (R * max(math.cos(s.phi0_rad), 1e-6))
    phi0 = min(max(s.phi0_rad + up_m / R, 0.0), math.pi / 2)
    r0 = s.r0_m + radial_m
    dpsi_a = side_m / r0
    return validate(
        replace(
            s,
            psi0_rad=s.psi0_rad + dpsi_a - dpsi_d,
            phi0_rad=phi0,
            r0_m=r0,
            defender_speed_mps=s.defender_speed_mps * v.defender_speed_factor,
            intruder_speed_mps=s.intruder_speed_mps * v.intruder_speed_factor,
        )
    )


def noisy_sensor(noise_sigma_m: float, seed: int) -> Callable[[LocalState], LocalState] | None:
    """The sensor model of a run: seeded white noise on every position the runner receives (None: none)."""
    if noise_sigma_m <= 0.0:
        return None
    rng = np.random.default_rng(seed)

    def sense(state: LocalState) -> LocalState:
        # (dataclasses.replace, by field introspection, took most of this hook's time: it runs per state)
        noisy = state.pos_ned_m + rng.normal(0.0, noise_sigma_m, 3)
        return LocalState(state.t_vehicle_s, noisy, state.vel_ned_mps, state.rx_mono_s, state.seq)

    return sense


class TrajectoryRecorder:
    """A Recorder that keeps both vehicles' game-frame positions per tick (for the xyz-vs-time plots)."""

    def __init__(self) -> None:
        """Empty trajectories."""
        self.t_s: list[float] = []
        self.defender_pos_g_m: list[list[float]] = []
        self.intruder_pos_g_m: list[list[float]] = []

    def scene(self, *, R_m: float, fence_radius_m: float, fence_altitude_m: float) -> None:
        """Not needed."""

    def tick(self, record: TickRecord) -> None:
        """Keep the two positions."""
        self.t_s.append(float(record.t_s))
        self.defender_pos_g_m.append([float(x) for x in record.defender_pos_g_m])
        self.intruder_pos_g_m.append([float(x) for x in record.intruder_pos_g_m])

    def event(self, t_s: float, text: str, level: str = "info") -> None:
        """Not needed."""

    def close(self) -> None:
        """Nothing to flush."""

    def arrays(self) -> dict[str, np.ndarray]:
        """``t_s`` (N,), ``defender_pos_g_m`` (N, 3), ``intruder_pos_g_m`` (N, 3)."""
        return {
            "t_s": np.asarray(self.t_s, dtype=float),
            "defender_pos_g_m": np.asarray(self.defender_pos_g_m, dtype=float).reshape(-1, 3),
            "intruder_pos_g_m": np.asarray(self.intruder_pos_g_m, dtype=float).reshape(-1, 3),
        }


def run_sim_varied(
    s: Scenario,
    v: Variation,
    *,
    recorder: Any = None,
    log: Callable[[str], None] = lambda _m: None,
    fast_start: bool = True,
    fdm: str = "native",
    wind: str = "",
    pool: SimPool | None = None,
) -> GameResult:
    """Play ``s`` (already varied by :func:`apply_variation`) on two lockstep sims; returns the result.

    ``pool``: a :class:`~perimeter_mav.runner.processes.SimPool` whose vehicles are reused (reset for this run)
    instead of starting two processes for it; the result is the same bit for bit.
    """
    d_extra: list[str] = []
    if fast_start:
        d_extra.extend(f"--param={p}" for p in FAST_START_PARAMS)
    if fdm != "native":
        d_extra.append(f"--fdm={fdm}")  # the rover has one model only
    wind_args = [f"--wind={wind}"] if wind else []
    d_extra.extend(wind_args)
    result = run_sim_game(
        s,
        lockstep=True,
        autopilot="ardupilot",
        recorder=recorder,
        log=log,
        defender_args=tuple(d_extra),
        intruder_args=tuple(wind_args),
        sensors=(
            noisy_sensor(v.noise_sigma_m, 2 * v.seed + 1),
            noisy_sensor(v.noise_sigma_m, 2 * v.seed + 2),
        ),
        seed=v.seed,
        thrust_scale=v.thrust_factor,
        motor_tau_scale=v.motor_tau_factor,
        pool=pool,
    )
    d_extra = [f"--seed={v.seed}", *d_extra]
    if v.thrust_factor != 1.0 or v.motor_tau_factor != 1.0:
        d_extra += [f"--thrust-scale={v.thrust_factor!r}", f"--motor-tau-scale={v.motor_tau_factor!r}"]
    result.sim_args = {"defender": d_extra, "intruder": [f"--seed={v.seed}", *wind_args]}
    return result
