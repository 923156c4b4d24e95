"""A low-order model of how a vehicle's closed loop follows velocity setpoints, and its simulation.

The runner commands velocities (``command_mode = "velocity"``); what the vehicle does with them is the
autopilot's business: its velocity loop, acceleration and jerk limits, the loop's own delay. This module
describes that whole chain -- commanded velocity ``u`` in, vehicle velocity ``v`` out -- by four numbers,
identified from the vehicle's own response (:mod:`perimeter_mav.identify`) and used by the ``predictive``
defender strategy (:mod:`perimeter_mav.strategy.predictive`).

The model, per axis-free 3-D vector (velocities m/s, times s):

- transport delay ``delay_s``: the command acts ``delay_s`` after it is issued (send, the autopilot's
  loop, the physics);
- first-order velocity lag ``lag_s``: ``dv/dt = (u(t - delay_s) - v) / lag_s``;
- acceleration limit ``accel_max_mps2`` on ``|dv/dt|`` (None: no limit);
- jerk limit ``jerk_max_mps3`` on ``|d2v/dt2|`` (None: no limit).

With ``lag_s = delay_s = 0`` and no limits the vehicle is the paper's point particle: it moves with the
commanded velocity instantly. The simulation steps ``step_s`` (default 5 ms); on a step where neither
limit binds the velocity follows the lag *exactly* (the exponential of the step, not an Euler step), so a
pure lag's step response is reproduced to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

DEFAULT_STEP_S = 0.005
MAX_LAG_S = 10.0  # a vehicle slower than this is not following its setpoints at all
MAX_DELAY_S = 5.0


class ModelError(ValueError):
    """A closed-loop model parameter outside its range; names the parameter, the value and the range."""


def _check(name: str, value: object, *, lo: float, hi: float, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not (lo <= float(value) <= hi):  # type: ignore[arg-type]
        what = f"a finite number in [{lo:g}, {hi:g}]"
        raise ModelError(f"{name} = {value!r} is not accepted: {what}" + (" (or none)" if allow_none else ""))


@dataclass(frozen=True, slots=True)
class ClosedLoopModel:
    """Commanded velocity -> vehicle velocity (see the module docstring). Times s, m/s^2, m/s^3."""

    lag_s: float = 0.0
    delay_s: float = 0.0
    accel_max_mps2: float | None = None
    jerk_max_mps3: float | None = None

    def __post_init__(self) -> None:
        """Validate every field, naming the one that is wrong."""
        _check("lag_s", self.lag_s, lo=0.0, hi=MAX_LAG_S)
        _check("delay_s", self.delay_s, lo=0.0, hi=MAX_DELAY_S)
        _check("accel_max_mps2", self.accel_max_mps2, lo=1e-3, hi=1e3, allow_none=True)
        _check("jerk_max_mps3", self.jerk_max_mps3, lo=1e-3, hi=1e5, allow_none=True)

    @property
    def horizon_s(self) -> float:
        """``delay_s + lag_s``: how long after a command the vehicle has, on average, done it.

        The centroid of the linear part's impulse response: to first order in the lag the vehicle moves as
        a point particle delayed by this much (docs/game.md, "The predictive defender").
        """
        return self.delay_s + self.lag_s

    @property
    def is_point(self) -> bool:
        """True for the point particle: no delay, no lag (limits are irrelevant then)."""
        return self.lag_s == 0.0 and self.delay_s == 0.0

    def params_vector(self) -> FloatArray:
        """``[lag, delay, accel_max, jerk_max]`` with ``inf`` for no limit (what the kernels take)."""
        return np.array(
            [
                self.lag_s,
                self.delay_s,
                math.inf if self.accel_max_mps2 is None else self.accel_max_mps2,
                math.inf if self.jerk_max_mps3 is None else self.jerk_max_mps3,
            ]
        )

    def to_json(self) -> dict[str, float | None]:
        """The model's JSON object (the ``model`` of ``perimeter-mav identify --json``)."""
        return {
            "lag_s": self.lag_s,
            "delay_s": self.delay_s,
            "accel_max_mps2": self.accel_max_mps2,
            "jerk_max_mps3": self.jerk_max_mps3,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ClosedLoopModel:
        """From :meth:`to_json`'s object (unknown keys are an error naming them)."""
        known = {"lag_s", "delay_s", "accel_max_mps2", "jerk_max_mps3"}
        extra = sorted(set(data) - known)
        if extra:
            raise ModelError(f"unknown model keys {extra}; accepted: {', '.join(sorted(known))}")
        return cls(
            lag_s=data.get("lag_s", 0.0),
            delay_s=data.get("delay_s", 0.0),
            accel_max_mps2=data.get("accel_max_mps2"),
            jerk_max_mps3=data.get("jerk_max_mps3"),
        )


POINT_MODEL = ClosedLoopModel()


@njit(cache=True, fastmath=False)
def _substep(
    v: FloatArray, a: FloatArray, u: FloatArray, params: FloatArray, h: float
) -> None:  # pragma: no cover - compiled
    """One step ``h`` of the model: updates ``v`` and ``a`` (the mean acceleration over the step) in place."""
    lag, amax, jmax = params[0], params[2], params[3]
    k = 1.0 / h if lag <= 0.0 else -math.expm1(-h / lag) / h  # exact lag: v += (u - v)(1 - e^(-h/lag))
    ad0 = (u[0] - v[0]) * k
    ad1 = (u[1] - v[1]) * k
    ad2 = (u[2] - v[2]) * k
    n = math.sqrt(ad0 * ad0 + ad1 * ad1 + ad2 * ad2)
    if n > amax:
        s = amax / n
        ad0 *= s
        ad1 *= s
        ad2 *= s
    if math.isinf(jmax):
        a[0], a[1], a[2] = ad0, ad1, ad2
    else:
        d0, d1, d2 = ad0 - a[0], ad1 - a[1], ad2 - a[2]
        nd = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        lim = jmax * h
        if nd > lim:
            s = lim / nd
            d0 *= s
            d1 *= s
            d2 *= s
        a[0] += d0
        a[1] += d1
        a[2] += d2
    v[0] += a[0] * h
    v[1] += a[1] * h
    v[2] += a[2] * h


@njit(cache=True, fastmath=False)
def simulate_kernel(
    t_cmd: FloatArray,
    u_cmd: FloatArray,
    u_before: FloatArray,
    t0: float,
    v0: FloatArray,
    a0: FloatArray,
    t_out: FloatArray,
    params: FloatArray,
    h: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:  # pragma: no cover - compiled
    """Velocity and displacement at ``t_out`` (sorted, >= t0) from rest state ``(v0, a0)`` at ``t0``.

    Commands ``u_cmd[i]`` hold from ``t_cmd[i]`` (sorted) to the next; before ``t_cmd[0]`` the command was
    ``u_before``. The delay shifts them: at time ``t`` the vehicle acts on the command of ``t - delay``.
    Returns ``(v_out (m, 3), disp_out (m, 3), a_final (3,))``.
    """
    delay = params[1]
    m = t_out.shape[0]
    v_out = np.empty((m, 3))
    p_out = np.empty((m, 3))
    v = v0.copy()
    a = a0.copy()
    p = np.zeros(3)
    u = np.empty(3)
    t = t0
    n_cmd = t_cmd.shape[0]
    j = -1  # index of the command in force (delayed); -1: u_before
    for i in range(m):
        target = t_out[i]
        while t < target - 1e-12:
            hh = min(h, target - t)
            tc = t - delay + 1e-12  # the command acting now was issued at t - delay
            while j + 1 < n_cmd and t_cmd[j + 1] <= tc:
                j += 1
            if j < 0:
                u[0], u[1], u[2] = u_before[0], u_before[1], u_before[2]
            else:
                u[0], u[1], u[2] = u_cmd[j, 0], u_cmd[j, 1], u_cmd[j, 2]
            vx, vy, vz = v[0], v[1], v[2]
            _substep(v, a, u, params, hh)
            p[0] += 0.5 * (vx + v[0]) * hh
            p[1] += 0.5 * (vy + v[1]) * hh
            p[2] += 0.5 * (vz + v[2]) * hh
            t += hh
        v_out[i, 0], v_out[i, 1], v_out[i, 2] = v[0], v[1], v[2]
        p_out[i, 0], p_out[i, 1], p_out[i, 2] = p[0], p[1], p[2]
    return v_out, p_out, a


@dataclass(frozen=True, slots=True)
class Response:
    """The model's response at the requested instants."""

    t_s: FloatArray  # (m,)
    vel_mps: FloatArray  # (m, 3)
    disp_m: FloatArray  # (m, 3) displacement from the start
    accel_end_mps2: FloatArray  # (3,) the model's acceleration at the last instant


def simulate(
    model: ClosedLoopModel,
    t_cmd_s: FloatArray,
    u_cmd_mps: FloatArray,
    t_out_s: FloatArray,
    *,
    t0_s: float | None = None,
    v0_mps: FloatArray | None = None,
    a0_mps2: FloatArray | None = None,
    u_before_mps: FloatArray | None = None,
    step_s: float = DEFAULT_STEP_S,
) -> Response:
    """The model driven by commands ``u_cmd_mps[i]`` (3-vectors, m/s) held from ``t_cmd_s[i]``.

    Starts at ``t0_s`` (default the first output instant) with velocity ``v0_mps`` and acceleration
    ``a0_mps2`` (default rest); before the first command the command was ``u_before_mps`` (default 0).
    """
    t_cmd = np.ascontiguousarray(t_cmd_s, dtype=np.float64).reshape(-1)
    u_cmd = np.ascontiguousarray(u_cmd_mps, dtype=np.float64).reshape(-1, 3)
    t_out = np.ascontiguousarray(t_out_s, dtype=np.float64).reshape(-1)
    if t_cmd.shape[0] != u_cmd.shape[0]:
        raise ValueError(f"t_cmd_s has {t_cmd.shape[0]} instants but u_cmd_mps {u_cmd.shape[0]} commands")
    if t_out.size and np.any(np.diff(t_out) < 0):
        raise ValueError("t_out_s must be sorted")
    if t_cmd.size and np.any(np.diff(t_cmd) < 0):
        raise ValueError("t_cmd_s must be sorted")
    if not (math.isfinite(step_s) and step_s > 0):
        raise ValueError(f"step_s = {step_s!r}: a finite number > 0")
    start = float(t_out[0]) if t0_s is None and t_out.size else float(t0_s or 0.0)
    if t_out.size and t_out[0] < start:
        raise ValueError(f"t_out_s starts at {t_out[0]!r}, before t0_s = {start!r}")
    z = np.zeros(3)
    v, p, a = simulate_kernel(
        t_cmd,
        u_cmd,
        z if u_before_mps is None else np.asarray(u_before_mps, dtype=np.float64),
        start,
        z if v0_mps is None else np.asarray(v0_mps, dtype=np.float64),
        z if a0_mps2 is None else np.asarray(a0_mps2, dtype=np.float64),
        t_out,
        model.params_vector(),
        float(step_s),
    )
    return Response(t_out, v, p, a)


def warm_up() -> None:
    """Compile (or load from the cache) the kernels now, not inside a game."""
    simulate(ClosedLoopModel(0.1, 0.05, 3.0, 10.0), np.zeros(1), np.ones((1, 3)), np.array([0.0, 0.1]))
