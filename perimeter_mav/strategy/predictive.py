"""The ``predictive`` defender: the optimal strategy, decided for the state the game will be in later.

Later means: when the vehicle has carried the decision out.

The first-order optimal law (:class:`~perimeter_mav.strategy.strategies.DefenderOptimal`) assumes the
defender moves with its command instantly. A vehicle does it ``H = delay_s + lag_s`` later on average
(:attr:`perimeter_mav.closedloop.ClosedLoopModel.horizon_s`, the centroid of its closed loop's impulse
response): the law's output acts on a state that is ``H`` old -- the paper's "delay in executing the
strategy". This strategy evaluates the same law at the state predicted for ``t + H``:

- the defender's own position from its identified closed loop (:mod:`perimeter_mav.closedloop`), started
  from the velocity it reports and driven by the commands it has already issued (exact for the delay: those
  commands are known) and then by the last one;
- the intruder's position by its reported velocity (constant over ``H``).

The aim is the optimal breaching point of the predicted configuration (with the same dispersal hedge). The
segment of Algorithm 1 is a chord whose direction is the tangent at its middle: it already leads the
vehicle by ``dl / 2`` along its path, so the segment is taken from the defender's position predicted over
only the rest of the lead, ``max(0, H - dl / (2 v_D))`` (in the paper's set-ups ``dl / 2`` exceeds
``v_D H``: the segment starts where the defender is). docs/game.md, "The predictive defender", has the
derivation and why this helps near the dispersal surface.

With the point model (``lag_s = delay_s = 0``) ``decide`` *is* the optimal strategy's, and ``aim_azimuth``
(which the first-order game calls, positions only) always is.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import numpy as np

from perimeter_mav.closedloop import ClosedLoopModel, simulate
from perimeter_mav.game.dispersal import DefenderHedge
from perimeter_mav.game.frames import norm
from perimeter_mav.game.pointgame import OptimalAim
from perimeter_mav.strategy.base import (
    Command,
    FloatArray,
    GameParams,
    Observation,
    Role,
    defender_command,
)

HISTORY_PAST_S = 1.0  # commands kept beyond the model's delay


def _on_hemisphere(p: FloatArray, R: float) -> FloatArray:
    """``p`` projected onto the hemisphere of radius ``R`` (not below the base)."""
    q = np.array([float(p[0]), float(p[1]), max(float(p[2]), 0.0)])
    n = norm(q)
    if n <= 0.0:
        return np.array([R, 0.0, 0.0])
    out: FloatArray = q * (R / n)
    return out


@dataclass(slots=True)
class Prediction:
    """What the strategy predicted at one decision (kept for telemetry and tests)."""

    t_s: float
    defender_pos_g_m: FloatArray  # predicted over the horizon, on the hemisphere
    intruder_pos_g_m: FloatArray  # predicted over the horizon, on the ground
    step_from_g_m: FloatArray  # where Algorithm 1's segment starts
    horizon_s: float


@dataclass(slots=True)
class DefenderPredictive:
    """The defender that plans on its identified closed loop (see the module docstring)."""

    params: GameParams
    role: Role = field(default="defender", init=False)
    name: str = field(default="predictive", init=False)
    policy: OptimalAim = field(init=False)  # the optimal defender's aim, with its dispersal hedge
    last: Prediction | None = field(default=None, init=False)
    _cmds: collections.deque[tuple[float, FloatArray]] = field(init=False)
    _prev: tuple[float, FloatArray, FloatArray, FloatArray] | None = field(default=None, init=False)
    _accel: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.policy = OptimalAim(self.params.R, self.params.nu, DefenderHedge(self.params.hedge_margin))
        self._cmds = collections.deque()
        self._accel = np.zeros(3)

    @property
    def model(self) -> ClosedLoopModel:
        """The closed loop it plans on."""
        return self.params.model

    def aim_azimuth(self, defender_pos_g_m: FloatArray, intruder_pos_g_m: FloatArray) -> float | None:
        """The optimal aim of these positions (no velocities, nothing to predict from)."""
        return self.policy.aim_azimuth(defender_pos_g_m, intruder_pos_g_m)

    def _velocities(self, obs: Observation) -> tuple[FloatArray, FloatArray]:
        """Reported velocities, else finite differences of the positions (zero on the first tick)."""
        d = np.asarray(obs.defender_pos_g_m, dtype=float)
        a = np.asarray(obs.intruder_pos_g_m, dtype=float)
        vd = None if obs.defender_vel_g_mps is None else np.asarray(obs.defender_vel_g_mps, dtype=float)
        va = None if obs.intruder_vel_g_mps is None else np.asarray(obs.intruder_vel_g_mps, dtype=float)
        if (vd is None or va is None) and self._prev is not None and obs.t_s > self._prev[0]:
            dt = obs.t_s - self._prev[0]
            vd = (d - self._prev[1]) / dt if vd is None else vd
            va = (a - self._prev[2]) / dt if va is None else va
        return (np.zeros(3) if vd is None else vd), (np.zeros(3) if va is None else va)

    def _command_history(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Issued commands still acting within the delay: times, velocities, and the one before them."""
        keep_from = t - self.model.delay_s - HISTORY_PAST_S
        while len(self._cmds) > 1 and self._cmds[1][0] <= keep_from:
            self._cmds.popleft()
        if not self._cmds:
            return np.zeros(0), np.zeros((0, 3)), np.zeros(3)
        times = np.array([c[0] for c in self._cmds])
        vels = np.array([c[1] for c in self._cmds])
        return times, vels, np.zeros(3)

    def predict(self, obs: Observation) -> Prediction:
        """The state the game will be in when this tick's decision has been carried out."""
        m = self.model
        p = self.params
        t = float(obs.t_s)
        d = np.asarray(obs.defender_pos_g_m, dtype=float)
        a = np.asarray(obs.intruder_pos_g_m, dtype=float)
        vd, va = self._velocities(obs)
        times, vels, before = self._command_history(t)
        # the model's acceleration now: its own response since the last decision, from the velocity
        # measured then (velocities are measured, accelerations are not)
        if self._prev is not None and t > self._prev[0]:
            since = simulate(
                m, times, vels, np.array([t]), t0_s=self._prev[0], v0_mps=self._prev[3],
                a0_mps2=self._accel, u_before_mps=before,
            )  # fmt: skip
            self._accel = since.accel_end_mps2
        horizon = m.horizon_s
        lead = max(0.0, horizon - p.dl / (2.0 * p.v_D))
        resp = simulate(
            m, times, vels, np.array([t + lead, t + horizon]), t0_s=t, v0_mps=vd, a0_mps2=self._accel,
            u_before_mps=before,
        )  # fmt: skip
        d_hat = _on_hemisphere(d + resp.disp_m[1], p.R)
        step_from = d.copy() if lead <= 0.0 else _on_hemisphere(d + resp.disp_m[0], p.R)
        a_hat = a + horizon * np.array([float(va[0]), float(va[1]), 0.0])
        a_hat[2] = a[2]
        self._prev = (t, d.copy(), a.copy(), vd.copy())
        return Prediction(t, d_hat, a_hat, step_from, horizon)

    def decide(self, obs: Observation) -> Command:
        """Algorithm 1's segment toward the optimal breaching point of the predicted configuration."""
        if self.model.is_point:  # exactly DefenderOptimal.decide
            return defender_command(
                self.params,
                obs.defender_pos_g_m,
                self.aim_azimuth(obs.defender_pos_g_m, obs.intruder_pos_g_m),
            )
        pred = self.predict(obs)
        self.last = pred
        aim = self.policy.aim_azimuth(pred.defender_pos_g_m, pred.intruder_pos_g_m)
        if aim is None:
            # the prediction says the game will be decided; until it is, keep going for the present one
            aim = self.policy.aim_azimuth(obs.defender_pos_g_m, obs.intruder_pos_g_m)
        cmd = defender_command(self.params, pred.step_from_g_m, aim)
        self._cmds.append((pred.t_s, cmd.vel_g_mps.copy()))
        return cmd
