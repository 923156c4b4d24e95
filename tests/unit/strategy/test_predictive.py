"""The predictive defender: exactly the optimal one without a lag; with one, the optimal law of the
predicted state, and a better closed loop on a lagging vehicle."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perimeter_mav.closedloop import ClosedLoopModel, simulate
from perimeter_mav.game.breaching import optimal_breaching
from perimeter_mav.game.frames import defender_position, intruder_position, relative_config
from perimeter_mav.game.pointgame import PointGameConfig, play_point_game
from perimeter_mav.strategy import GameParams, Observation, make_strategy

SIM = ClosedLoopModel(lag_s=0.113, delay_s=0.046, accel_max_mps2=2.53, jerk_max_mps3=16.8)
COMPARE = GameParams(R=10.0, nu=1.0, dl=1.36, dl_prime=0.36, v_D=1.0, v_A=0.6)


@pytest.mark.parametrize(
    ("R", "z0", "vd", "va", "base"),
    [
        (3.0, (0.9, 0.3 * math.pi, 6.0), 0.8, 0.8, False),  # scale sweep, R = 3
        (100.0, (0.9, 0.3 * math.pi, 200.0), 0.8, 0.8, False),
        (10.0, (0.3, 0.2 * math.pi, 20.0), 1.0, 0.6, True),  # compare C1
        (10.0, (1.2, 0.2 * math.pi, 25.0), 1.0, 0.6, True),  # compare C4: the dispersal surface
    ],
)
def test_zero_lag_is_the_optimal_defender_on_the_point_model(R, z0, vd, va, base):
    cfg = PointGameConfig(R=R, psi0=z0[0], phi0=z0[1], r0=z0[2], v_D=vd, v_A=va, nu=1.0,
                          end_on_defender_base=base)  # fmt: skip
    params = GameParams(R=R, nu=1.0, dl=vd * cfg.dt_s, dl_prime=va * cfg.dt_s, v_D=vd, v_A=va)
    games = [
        play_point_game(
            cfg, make_strategy("defender", name, params), make_strategy("intruder", "optimal", params)
        )
        for name in ("optimal", "predictive")
    ]
    opt, pred = games
    assert pred.terminal_event == opt.terminal_event
    assert pred.t_final_s == opt.t_final_s
    assert pred.l_d_over_R == opt.l_d_over_R and pred.l_s_over_R == opt.l_s_over_R
    np.testing.assert_array_equal(pred.defender_traj_g_m, opt.defender_traj_g_m)
    np.testing.assert_array_equal(pred.intruder_traj_g_m, opt.intruder_traj_g_m)


_finite = st.floats(-2.0, 2.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-math.pi, math.pi),
    st.floats(0.0, math.pi / 2),
    st.floats(-math.pi, math.pi),
    st.floats(10.5, 60.0),
    st.tuples(_finite, _finite, _finite),
    st.tuples(_finite, _finite, _finite),
)
def test_zero_lag_decides_exactly_what_the_optimal_defender_decides(psi_d, phi, psi_a, r, vd, va):
    d = defender_position(psi_d, phi, 10.0)
    a = intruder_position(psi_a, r)
    obs = Observation(0.0, d, a, np.array(vd), np.array(va))
    want = make_strategy("defender", "optimal", COMPARE).decide(obs)
    got = make_strategy("defender", "predictive", COMPARE).decide(obs)
    for field in ("pos_g_m", "vel_g_mps"):
        np.testing.assert_array_equal(getattr(got, field), getattr(want, field))
    assert got.aim_azimuth_rad == want.aim_azimuth_rad


def test_lagging_vehicle_is_decided_for_its_predicted_state():
    """At steady state (commanded = flown velocity for long) the prediction is D + v H, A + v_A H."""
    params = dataclasses.replace(COMPARE, model=SIM)
    strat = make_strategy("defender", "predictive", params)
    H = SIM.horizon_s
    d0 = defender_position(0.0, 0.6, 10.0)
    a0 = intruder_position(1.2, 25.0)
    va = np.array([-0.5, -0.2, 0.0])
    # cruise: each tick the vehicle flies the velocity it was told the tick before (the model's steady state
    # for a constant command; the first ticks settle the model's acceleration)
    cmd = strat.decide(Observation(0.0, d0, a0, np.zeros(3), va))
    v = cmd.vel_g_mps
    d, a = d0, a0
    for k in range(1, 60):
        d = d + v * 0.05
        d = d * (10.0 / np.linalg.norm(d))
        a = a + va * 0.05
        cmd = strat.decide(Observation(0.05 * k, d, a, v.copy(), va))
        v = cmd.vel_g_mps
    pred = strat.last
    assert pred is not None and pred.horizon_s == pytest.approx(H)
    # the model's own displacement over H with the commands in its history, computed afresh
    times = np.array([c[0] for c in strat._cmds][:-1])
    vels = np.array([c[1] for c in strat._cmds][:-1])
    disp = simulate(SIM, times, vels, np.array([pred.t_s + H]), t0_s=pred.t_s, v0_mps=vels[-1],
                    a0_mps2=strat._accel).disp_m[0]  # fmt: skip
    expect_d = d + disp
    expect_d *= 10.0 / np.linalg.norm(expect_d)
    np.testing.assert_allclose(pred.defender_pos_g_m, expect_d, atol=1e-12)
    assert np.linalg.norm(pred.defender_pos_g_m - d) == pytest.approx(H * np.linalg.norm(v), rel=0.05)
    np.testing.assert_allclose(pred.intruder_pos_g_m, a + va * H, atol=1e-12)
    # the aim is the optimal breaching point of the predicted configuration
    cfg = relative_config(pred.defender_pos_g_m, pred.intruder_pos_g_m)
    theta, _ = optimal_breaching(cfg.psi_rad, cfg.phi_rad, cfg.r_m, 10.0, 1.0)
    assert cmd.aim_azimuth_rad == pytest.approx(cfg.psi_defender_rad + theta, abs=1e-9)
    # Algorithm 1's chord leads by dl / 2 = 0.68 m > v_D H: the segment starts at the defender itself
    np.testing.assert_array_equal(pred.step_from_g_m, d)


def lagged_descent(name: str, model: ClosedLoopModel) -> tuple[float, float]:
    """Configuration C4 of the comparison played with a defender that flies ``model``'s closed loop.

    The defender's velocity is the model's response to the commands (plus the runner's pull onto the
    hemisphere), the intruder a point particle; returns (time the defender reaches the base, l_s / R).
    """
    params = dataclasses.replace(COMPARE, model=model)
    dstrat = make_strategy("defender", name, params)
    istrat = make_strategy("intruder", "optimal", params)
    d = defender_position(0.0, 0.2 * math.pi, 10.0)
    a = intruder_position(1.2, 25.0)
    v = np.zeros(3)
    acc = np.zeros(3)
    t_cmd: list[float] = []
    u_cmd: list[np.ndarray] = []
    for k in range(800):
        t = 0.05 * k
        if d[2] <= 0.25:
            return t, float(np.linalg.norm(d - a)) / 10.0
        obs = Observation(t, d.copy(), a.copy(), v.copy(), None)
        dc, ac = dstrat.decide(obs), istrat.decide(obs)
        rho = float(np.linalg.norm(d))
        t_cmd.append(t)
        u_cmd.append(dc.vel_g_mps + (10.0 - rho) / rho * d)
        resp = simulate(model, np.array(t_cmd), np.array(u_cmd), np.array([t + 0.05]), t0_s=t, v0_mps=v,
                        a0_mps2=acc)  # fmt: skip
        d = d + resp.disp_m[0]
        v, acc = resp.vel_mps[0], resp.accel_end_mps2
        a = a + ac.vel_g_mps * 0.05
    raise AssertionError("the defender never reached the base")


def test_prediction_ends_the_oscillation_of_a_lagging_defender_on_the_dispersal_surface():
    # first order: the defender reaches the base at 15.14 s, l_s / R = 0.675 (docs/experiments.md)
    t_opt, ls_opt = lagged_descent("optimal", SIM)
    t_pred, ls_pred = lagged_descent("predictive", SIM)
    assert t_pred < 15.6 < t_opt  # the optimal law swings about the intruder's azimuth near the base
    assert ls_pred > ls_opt + 0.05
