"""Identifying a vehicle's closed loop (:class:`~perimeter_mav.closedloop.ClosedLoopModel`) from its response.

Pure: the excitation program the vehicle is flown through, and the fit of the model to what it did. The
MAVLink experiment that flies the program is :mod:`perimeter_mav.runner.identify`; the command is
``perimeter-mav identify`` (docs/runner.md, "Identifying a vehicle").

**Excitation** (:func:`excitation`): velocity commands in the vehicle's local NED frame at the game's
speed ``V``, each segment ending where it began so the vehicle stays near its hover point: steps
(``0 -> V -> 0`` north, ``0 -> V -> -V -> 0`` east: a reversal is a step of ``2V``), ramps (``0 -> V``
and back, 3 s each), a constant-speed turn at the curvature of a small hemisphere (radius ``turn_radius_m``,
like the defender's great circle at R = 3 m), and climbing / descending diagonal steps (the defender
descends the dome). Between segments the command is zero for a while (the stops are steps too).

**Fit** (:func:`fit`): the model is simulated on the recorded command history (commands held from the
vehicle-clock instant they were sent) from the first measured velocity, and its velocity is compared with
every measured velocity sample (3 axes). The parameters minimise the mean squared error: a grid over
delay x lag for the linear model (no limits) starts a Nelder-Mead search over all four (positive by
construction: delay and lag as absolute values, the limits as logarithms). Reported: RMS and maximum error
(m/s), the fit percentage ``100 (1 - |v - v_model| / |v - mean v|)`` (100: perfect, 0: no better than the
mean), the same per segment kind, and the linear model's fit beside (how much the limits matter).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from perimeter_mav.closedloop import ClosedLoopModel, simulate

FloatArray = NDArray[np.float64]

DEFAULT_SPEED_MPS = 1.0
DEFAULT_TURN_RADIUS_M = 3.0
FIT_STEP_S = 0.005
GRID_DELAYS_S = tuple(0.02 * k for k in range(16))  # 0 .. 0.30 s
GRID_LAGS_S = (0.02, 0.05, 0.08, 0.12, 0.18, 0.25, 0.35, 0.5, 0.75)
ACCEL_BOUNDS = (0.05, 1e3)
JERK_BOUNDS = (0.05, 1e5)


@dataclass(frozen=True, slots=True)
class Segment:
    """One piece of the excitation: ``velocity(s)`` (NED m/s) for ``0 <= s < duration_s``."""

    name: str
    kind: str  # "hold", "step", "ramp", "turn", "vertical"
    duration_s: float
    velocity: Callable[[float], FloatArray] = field(repr=False, compare=False)


def _const(v: tuple[float, float, float]) -> Callable[[float], FloatArray]:
    arr = np.array(v, dtype=float)
    return lambda _s: arr


def _ramp(v: tuple[float, float, float], duration_s: float, *, up: bool) -> Callable[[float], FloatArray]:
    arr = np.array(v, dtype=float)

    def f(s: float) -> FloatArray:
        frac = min(max(s / duration_s, 0.0), 1.0)
        out: FloatArray = arr * (frac if up else 1.0 - frac)
        return out

    return f


def _turn(speed: float, rate: float) -> Callable[[float], FloatArray]:
    def f(s: float) -> FloatArray:
        return np.array([speed * math.cos(rate * s), speed * math.sin(rate * s), 0.0])

    return f


def excitation(
    speed_mps: float = DEFAULT_SPEED_MPS, *, turn_radius_m: float = DEFAULT_TURN_RADIUS_M, climb: bool = True
) -> list[Segment]:
    """The identification program (see the module docstring); ``climb=False`` leaves out vertical moves."""
    if not (math.isfinite(speed_mps) and 0.05 <= speed_mps <= 10.0):
        raise ValueError(f"speed_mps = {speed_mps!r}: accepted [0.05, 10] m/s")
    if not (math.isfinite(turn_radius_m) and turn_radius_m > 0.0):
        raise ValueError(f"turn_radius_m = {turn_radius_m!r}: a finite number > 0")
    V = float(speed_mps)
    d = V / math.sqrt(2.0)
    rate = V / turn_radius_m
    half_turn_s = math.pi / rate
    z = (0.0, 0.0, 0.0)
    segs = [
        Segment("hold", "hold", 2.0, _const(z)),
        Segment("step north", "step", 3.0, _const((V, 0.0, 0.0))),
        Segment("stop", "step", 2.5, _const(z)),
        Segment("step east", "step", 3.0, _const((0.0, V, 0.0))),
        Segment("reverse west", "step", 3.0, _const((0.0, -V, 0.0))),
        Segment("stop", "step", 2.5, _const(z)),
        Segment("ramp up south", "ramp", 3.0, _ramp((-V, 0.0, 0.0), 3.0, up=True)),
        Segment("ramp down south", "ramp", 3.0, _ramp((-V, 0.0, 0.0), 3.0, up=False)),
        Segment("stop", "step", 1.0, _const(z)),
        Segment("half turn", "turn", half_turn_s, _turn(V, rate)),
        Segment("stop", "step", 2.5, _const(z)),
        Segment("back from the turn", "step", 2.0 * turn_radius_m / V, _const((0.0, -V, 0.0))),
        Segment("stop", "step", 2.5, _const(z)),
    ]
    if climb:
        segs += [
            Segment("descend north", "vertical", 2.0, _const((d, 0.0, d))),
            Segment("stop", "vertical", 2.0, _const(z)),
            Segment("climb south", "vertical", 2.0, _const((-d, 0.0, -d))),
            Segment("stop", "vertical", 2.5, _const(z)),
        ]
    return segs


def program_duration_s(segments: list[Segment]) -> float:
    """Total length of a program (s)."""
    return float(sum(s.duration_s for s in segments))


def command_at(segments: list[Segment], t_s: float) -> tuple[FloatArray, int]:
    """The commanded NED velocity ``t_s`` into the program and the index of its segment.

    Past the end: zero and ``len(segments)``.
    """
    start = 0.0
    for i, seg in enumerate(segments):
        if t_s < start + seg.duration_s:
            return np.asarray(seg.velocity(max(t_s - start, 0.0)), dtype=float), i
        start += seg.duration_s
    return np.zeros(3), len(segments)


@dataclass(frozen=True, slots=True)
class Record:
    """What the vehicle was commanded and what it did, on the vehicle's clock (s)."""

    t_cmd_s: FloatArray  # (n,) when each command was sent
    cmd_vel_ned_mps: FloatArray  # (n, 3)
    cmd_segment: NDArray[np.int64]  # (n,) index of each command's segment
    t_state_s: FloatArray  # (m,) LOCAL_POSITION_NED time_boot_ms / 1000
    vel_ned_mps: FloatArray  # (m, 3)
    pos_ned_m: FloatArray  # (m, 3)
    segment_kinds: tuple[str, ...]  # kind of each segment (indexed by cmd_segment)

    def __post_init__(self) -> None:
        """Check the shapes (a record that cannot be fitted is an error naming what is wrong)."""
        n, m = self.t_cmd_s.shape[0], self.t_state_s.shape[0]
        if self.cmd_vel_ned_mps.shape != (n, 3) or self.cmd_segment.shape != (n,):
            raise ValueError(f"record: {n} command instants but commands {self.cmd_vel_ned_mps.shape}")
        if self.vel_ned_mps.shape != (m, 3) or self.pos_ned_m.shape != (m, 3):
            raise ValueError(f"record: {m} state instants but velocities {self.vel_ned_mps.shape}")
        if n < 2 or m < 10:
            raise ValueError(f"record: too short to fit ({n} commands, {m} states)")

    def window(self) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
        """The states during the program: their times, velocities and the segment each one falls in."""
        t0, t1 = float(self.t_cmd_s[0]), float(self.t_cmd_s[-1])
        keep = (self.t_state_s >= t0) & (self.t_state_s <= t1)
        ts = self.t_state_s[keep]
        idx = np.searchsorted(self.t_cmd_s, ts, side="right") - 1
        return ts, self.vel_ned_mps[keep], self.cmd_segment[np.clip(idx, 0, None)]

    def to_json(self) -> dict[str, Any]:
        """Plain JSON arrays (the ``data`` of the identify JSON)."""
        return {
            "t_cmd_s": self.t_cmd_s.tolist(),
            "cmd_vel_ned_mps": self.cmd_vel_ned_mps.tolist(),
            "cmd_segment": self.cmd_segment.tolist(),
            "t_state_s": self.t_state_s.tolist(),
            "vel_ned_mps": self.vel_ned_mps.tolist(),
            "pos_ned_m": self.pos_ned_m.tolist(),
            "segment_kinds": list(self.segment_kinds),
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Record:
        """From :meth:`to_json`'s object."""
        return cls(
            np.asarray(d["t_cmd_s"], dtype=float),
            np.asarray(d["cmd_vel_ned_mps"], dtype=float).reshape(-1, 3),
            np.asarray(d["cmd_segment"], dtype=np.int64),
            np.asarray(d["t_state_s"], dtype=float),
            np.asarray(d["vel_ned_mps"], dtype=float).reshape(-1, 3),
            np.asarray(d["pos_ned_m"], dtype=float).reshape(-1, 3),
            tuple(d["segment_kinds"]),
        )


@dataclass(frozen=True, slots=True)
class FitError:
    """How well a model reproduces the measured velocities."""

    rms_mps: float  # RMS over samples and the 3 axes
    max_mps: float  # largest error vector norm
    fit_percent: float  # 100 (1 - |e| / |v - mean v|)
    samples: int

    def to_json(self) -> dict[str, float | int | None]:
        """The JSON object of a fit error (null where undefined, e.g. the fit percentage of a hold)."""

        def num(v: float) -> float | None:
            return v if math.isfinite(v) else None

        return {
            "rms_mps": num(self.rms_mps),
            "max_mps": num(self.max_mps),
            "fit_percent": num(self.fit_percent),
            "samples": self.samples,
        }


@dataclass(frozen=True, slots=True)
class FitResult:
    """The identified model and how well it fits (overall, per segment kind), beside the linear model."""

    model: ClosedLoopModel
    error: FitError
    per_kind: dict[str, FitError]
    linear_model: ClosedLoopModel
    linear_error: FitError
    evaluations: int

    def to_json(self) -> dict[str, Any]:
        """``model``, ``fit`` (with ``per_kind``), ``linear`` (model and fit) -- the identify JSON's core."""
        return {
            "model": self.model.to_json(),
            "fit": {**self.error.to_json(), "per_kind": {k: e.to_json() for k, e in self.per_kind.items()}},
            "linear": {"model": self.linear_model.to_json(), "fit": self.linear_error.to_json()},
            "evaluations": self.evaluations,
        }


def _error(v_meas: FloatArray, v_model: FloatArray) -> FitError:
    e = v_model - v_meas
    norm_e = float(np.sqrt(np.sum(e * e)))
    dev = v_meas - v_meas.mean(axis=0)
    norm_dev = float(np.sqrt(np.sum(dev * dev)))
    return FitError(
        rms_mps=float(np.sqrt(np.mean(e * e))) if e.size else math.nan,
        max_mps=float(np.max(np.linalg.norm(e, axis=1))) if e.size else math.nan,
        fit_percent=100.0 * (1.0 - norm_e / norm_dev) if norm_dev > 0 else math.nan,
        samples=int(v_meas.shape[0]),
    )


def model_response(model: ClosedLoopModel, record: Record, *, step_s: float = FIT_STEP_S) -> FloatArray:
    """The model's velocity at the record's in-window state instants (from the first measured one)."""
    ts, vs, _ = record.window()
    return simulate(
        model, record.t_cmd_s, record.cmd_vel_ned_mps, ts, t0_s=float(ts[0]), v0_mps=vs[0], step_s=step_s
    ).vel_mps


def evaluate(model: ClosedLoopModel, record: Record, *, step_s: float = FIT_STEP_S) -> FitError:
    """The fit error of ``model`` on ``record``."""
    _, vs, _ = record.window()
    return _error(vs, model_response(model, record, step_s=step_s))


def _model_of(x: FloatArray) -> ClosedLoopModel:
    return ClosedLoopModel(
        lag_s=min(abs(float(x[0])), 10.0),
        delay_s=min(abs(float(x[1])), 5.0),
        accel_max_mps2=float(np.clip(math.exp(min(float(x[2]), 50.0)), *ACCEL_BOUNDS)),
        jerk_max_mps3=float(np.clip(math.exp(min(float(x[3]), 50.0)), *JERK_BOUNDS)),
    )


def fit(record: Record, *, step_s: float = FIT_STEP_S) -> FitResult:
    """Identify the four-parameter model from ``record`` (see the module docstring)."""
    from scipy.optimize import minimize

    ts, vs, seg = record.window()
    if ts.shape[0] < 10:
        raise ValueError(f"record: only {ts.shape[0]} states during the program: nothing to fit")
    evaluations = 0

    def cost(model: ClosedLoopModel) -> float:
        nonlocal evaluations
        evaluations += 1
        e = model_response(model, record, step_s=step_s) - vs
        return float(np.mean(e * e))

    best_lin = min(
        (ClosedLoopModel(lag_s=lag, delay_s=delay) for delay in GRID_DELAYS_S for lag in GRID_LAGS_S),
        key=cost,
    )
    res_lin = minimize(
        lambda x: cost(ClosedLoopModel(lag_s=min(abs(x[0]), 10.0), delay_s=min(abs(x[1]), 5.0))),
        np.array([best_lin.lag_s, best_lin.delay_s]),
        method="Nelder-Mead",
        options={"xatol": 1e-4, "fatol": 1e-10, "maxiter": 300},
    )
    linear = ClosedLoopModel(lag_s=min(abs(res_lin.x[0]), 10.0), delay_s=min(abs(res_lin.x[1]), 5.0))
    # the limited model, from the linear one with limits that bind on the steps, and from a fast lag
    starts = [
        np.array([linear.lag_s, linear.delay_s, math.log(3.0), math.log(15.0)]),
        np.array([0.5 * linear.lag_s, linear.delay_s, math.log(2.0), math.log(8.0)]),
    ]
    best = None
    for x0 in starts:
        res = minimize(
            lambda x: cost(_model_of(x)),
            x0,
            method="Nelder-Mead",
            options={"xatol": 1e-4, "fatol": 1e-10, "maxiter": 800},
        )
        if best is None or res.fun < best.fun:
            best = res
    assert best is not None
    model = _model_of(best.x)
    if cost(linear) <= cost(model):
        model = linear  # the limits do not help: no limits
    v_model = model_response(model, record, step_s=step_s)
    kinds = record.segment_kinds
    per_kind = {}
    for kind in sorted(set(kinds)):
        mask = np.array([kinds[i] == kind if i < len(kinds) else False for i in seg], dtype=bool)
        if mask.sum() >= 5:
            per_kind[kind] = _error(vs[mask], v_model[mask])
    return FitResult(
        model=model,
        error=_error(vs, v_model),
        per_kind=per_kind,
        linear_model=linear,
        linear_error=_error(vs, model_response(linear, record, step_s=step_s)),
        evaluations=evaluations,
    )
