"""The first-order game: exact terminal events and the paper's metrics against theory."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from perimeter_mav.game import GameInputError, PointGameConfig, play_point_game, solve
from perimeter_mav.strategy import GameParams, make_strategy


@pytest.mark.parametrize("R", [3.0, 10.0, 100.0])
def test_intruder_win_is_exact_and_matches_target_times(R):
    # Under optimal play the breaching point is fixed, so the game must end exactly at tau_A, and the
    # defender's remaining arc then is v_D * payoff: l_d / R = v_D p / R, independent of R (scale invariance).
    v = 0.8
    cfg = PointGameConfig(R=R, psi0=0.9, phi0=0.3 * math.pi, r0=2 * R, v_D=v, v_A=v, dt_s=0.05)
    res = play_point_game(cfg)
    sol = solve(0.9, 0.3 * math.pi, 2 * R, R, 1.0, v_D=v)
    assert res.winner == "intruder" and res.terminal_event == "breach"
    assert math.hypot(*res.intruder_pos_g_m[:2]) == pytest.approx(R, rel=1e-12)  # exactly on the perimeter
    assert res.t_final_s == pytest.approx(sol.tau_intruder_s, rel=1e-9)  # not one step late
    assert res.l_d_over_R == pytest.approx(v * sol.payoff_s / R, rel=1e-6)
    assert res.l_s_over_R is None  # the defender did not win
    assert np.all(np.linalg.norm(res.defender_traj_g_m, axis=1) == pytest.approx(R, rel=1e-12))


def test_l_d_over_R_is_scale_invariant_in_theory():
    values = [
        play_point_game(
            PointGameConfig(R=R, psi0=0.9, phi0=0.3 * math.pi, r0=2 * R, v_D=0.8, v_A=0.8)
        ).l_d_over_R
        for R in (3.0, 30.0, 300.0)
    ]
    assert max(values) - min(values) < 1e-6


def test_defender_win_records_base_and_capture_with_both_metrics():
    R = 10.0
    cfg = PointGameConfig(R=R, psi0=0.4, phi0=0.2, r0=3 * R, v_D=1.0, v_A=0.6, nu=1.0, dt_s=0.02)
    res = play_point_game(cfg)
    assert res.winner == "defender"
    assert res.terminal_event == "capture"
    base = res.events["defender_base"]
    cap = res.events["capture"]
    assert base.t_s <= cap.t_s
    assert base.defender_pos_g_m[2] == pytest.approx(0.0, abs=1e-9 * R)
    assert res.l_s_over_R == pytest.approx(np.linalg.norm(base.defender_pos_g_m - base.intruder_pos_g_m) / R)
    assert math.hypot(*cap.intruder_pos_g_m[:2]) > R
    res_cap = play_point_game(dataclasses.replace(cfg, l_s_event="capture"))
    assert res_cap.l_s_over_R == pytest.approx(
        np.linalg.norm(cap.defender_pos_g_m - cap.intruder_pos_g_m) / R
    )


def test_end_on_defender_base_stops_there():
    R = 10.0
    # In first-order play the defender reaches the base at the intruder's azimuth: base and capture coincide.
    cfg = PointGameConfig(R=R, psi0=0.9, phi0=0.3 * math.pi, r0=3 * R, v_D=1.0, v_A=0.6, nu=1.0, dt_s=0.05)
    full = play_point_game(cfg)
    early = play_point_game(dataclasses.replace(cfg, end_on_defender_base=True))
    assert early.t_final_s == pytest.approx(early.events["defender_base"].t_s)
    assert early.events["defender_base"].t_s == pytest.approx(full.events["defender_base"].t_s)
    assert early.defender_pos_g_m[2] == pytest.approx(0.0, abs=1e-9 * R)
    # A defender that starts on the base ends the game at once under this reading.
    on_base = play_point_game(dataclasses.replace(cfg, phi0=0.0, end_on_defender_base=True))
    assert on_base.terminal_event == "defender_base" and on_base.t_final_s == 0.0
    assert on_base.winner == "defender"


def test_fractional_last_step_does_not_depend_on_dt():
    cfgs = [
        PointGameConfig(R=10.0, psi0=0.9, phi0=0.9, r0=20.0, v_D=1.0, v_A=1.0, dt_s=dt) for dt in (0.3, 0.07)
    ]
    a, b = (play_point_game(c) for c in cfgs)
    assert a.t_final_s == pytest.approx(b.t_final_s, rel=1e-9)


def test_timeout():
    cfg = PointGameConfig(R=10.0, psi0=0.9, phi0=0.9, r0=200.0, v_D=1.0, v_A=1.0, t_max_s=2.0)
    res = play_point_game(cfg)
    assert res.terminal_event == "timeout" and res.winner is None
    assert res.t_final_s == pytest.approx(2.0)


def test_strategies_plug_into_the_point_game():
    R = 10.0
    gp = GameParams(R=R, nu=1.0, dl=0.05, dl_prime=0.03, v_D=1.0, v_A=0.6, defender_step="arc")
    cfg = PointGameConfig(R=R, psi0=0.9, phi0=0.3 * math.pi, r0=3 * R, v_D=1.0, v_A=0.6, nu=1.0, dt_s=0.05)
    for name in ("optimal", "baseline"):
        res = play_point_game(
            cfg, make_strategy("defender", name, gp), make_strategy("intruder", "optimal", gp)
        )
        assert res.winner == "defender"
        assert res.l_s_over_R is not None and res.l_s_over_R > 0


def test_config_validation_names_the_field():
    with pytest.raises(GameInputError, match="r0"):
        PointGameConfig(R=10.0, psi0=0.0, phi0=0.5, r0=9.0)
    with pytest.raises(GameInputError, match="dt_s"):
        PointGameConfig(R=10.0, psi0=0.0, phi0=0.5, r0=20.0, dt_s=0.0)
    with pytest.raises(GameInputError, match="l_s_event"):
        PointGameConfig(R=10.0, psi0=0.0, phi0=0.5, r0=20.0, l_s_event="never")  # type: ignore[arg-type]
