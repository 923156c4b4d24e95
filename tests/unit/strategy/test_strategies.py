"""Strategies: registry, commands, and the anti-chattering rules on the dispersal surface."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perimeter_mav.game import GameInputError, optimal_breaching
from perimeter_mav.game.dispersal import DefenderHedge, SideHysteresis
from perimeter_mav.game.frames import defender_position, great_circle_angle, intruder_position
from perimeter_mav.strategy import GameParams, Observation, make_strategy, strategy_names

PARAMS = GameParams(R=10.0, nu=1.0, dl=0.72, dl_prime=0.72, v_D=0.8, v_A=0.8)


def test_registry_names_and_errors():
    assert strategy_names("defender") == ["baseline", "optimal", "predictive"]
    assert strategy_names("intruder") == ["optimal", "straight"]
    with pytest.raises(GameInputError, match="one of 'baseline', 'optimal'"):
        make_strategy("defender", "greedy", PARAMS)
    with pytest.raises(GameInputError, match="role"):
        make_strategy("referee", "optimal", PARAMS)


def test_optimal_players_aim_at_the_optimal_breaching_point():
    d = defender_position(0.3, 0.9, 10.0)
    a = intruder_position(1.2, 20.0)
    obs = Observation(0.0, d, a)
    theta, _ = optimal_breaching(0.9, 0.9, 20.0, 10.0, 1.0)
    for role in ("defender", "intruder"):
        cmd = make_strategy(role, "optimal", PARAMS).decide(obs)
        assert cmd.aim_azimuth_rad == pytest.approx(0.3 + theta, abs=1e-12)
    dcmd = make_strategy("defender", "optimal", PARAMS).decide(obs)
    assert np.linalg.norm(dcmd.pos_g_m) == pytest.approx(10.0)  # stays on the hemisphere
    assert np.linalg.norm(dcmd.pos_g_m - d) == pytest.approx(0.72)  # eq. (9): chord dl
    assert np.linalg.norm(dcmd.vel_g_mps) == pytest.approx(0.8)
    icmd = make_strategy("intruder", "optimal", PARAMS).decide(obs)
    assert np.linalg.norm(icmd.pos_g_m - a) == pytest.approx(0.72)


def test_baseline_and_straight_aim_at_the_intruders_azimuth():
    d = defender_position(0.3, 0.9, 10.0)
    a = intruder_position(1.2, 20.0)
    obs = Observation(0.0, d, a)
    base = make_strategy("defender", "baseline", PARAMS).decide(obs)
    assert base.aim_azimuth_rad == pytest.approx(1.2)
    assert great_circle_angle(base.pos_g_m, base.aim_g_m) < great_circle_angle(d, base.aim_g_m)
    straight = make_strategy("intruder", "straight", PARAMS).decide(obs)
    assert straight.aim_azimuth_rad == pytest.approx(1.2)
    np.testing.assert_allclose(straight.pos_g_m, intruder_position(1.2, 20.0 - 0.72), atol=1e-12)


def test_raw_solver_flips_sides_when_psi_changes_sign():
    # The problem the rules solve: psi alternating +-1e-6 flips the raw breaching angle every tick.
    signs = {math.copysign(1, optimal_breaching(s * 1e-6, 0.2, 20.0, 10.0, 1.0)[0]) for s in (1, -1)}
    assert signs == {1.0, -1.0}


def test_intruder_side_hysteresis_does_not_chatter():
    rule = SideHysteresis(margin_s=0.05)
    chosen = [rule.choose(s * 1e-6, 0.2, 20.0, 10.0, 1.0) for s in [1, -1] * 50]
    assert all(t > 0 for t in chosen)  # stays on its first side
    assert rule.switches == 0
    # ... but follows a real change of side (payoff gap beyond the margin)
    assert rule.choose(-0.3, 0.2, 20.0, 10.0, 1.0) < 0
    assert rule.switches == 1


def test_intruder_hysteresis_costs_at_most_the_margin():
    from tests.unit.game.brute import payoff

    rule = SideHysteresis(margin_s=0.05)
    rule.choose(1e-3, 0.2, 20.0, 10.0, 1.0)
    for psi in np.linspace(0.0, -0.2, 41):
        theta = rule.choose(psi, 0.2, 20.0, 10.0, 1.0)
        best, _ = optimal_breaching(psi, 0.2, 20.0, 10.0, 1.0)
        loss = payoff(best, psi, 0.2, 20.0, 10.0) - payoff(theta, psi, 0.2, 20.0, 10.0)
        assert -1e-12 <= loss <= 0.05 + 1e-12


def test_defender_hedge_holds_the_middle_while_tied():
    rule = DefenderHedge(margin=0.05)
    chosen = [rule.choose(s * 1e-6, 0.2, 20.0, 10.0, 1.0) for s in [1, -1] * 20]
    assert max(abs(t) for t in chosen) < 1e-3  # aims (nearly) straight down its meridian
    assert rule.hedged_ticks == 40
    far = rule.choose(0.5, 0.2, 20.0, 10.0, 1.0)
    assert far == optimal_breaching(0.5, 0.2, 20.0, 10.0, 1.0)[0]  # outside the tie band: the optimum


def test_params_validation_names_field():
    with pytest.raises(GameInputError, match="dl_prime"):
        GameParams(R=10.0, nu=1.0, dl=0.7, dl_prime=-1.0)
    with pytest.raises(GameInputError, match="nu"):
        GameParams(R=10.0, nu=1.2, dl=0.7, dl_prime=0.7)


def test_defender_hedge_is_continuous_across_the_dispersal_surface():
    # A vehicle that lags its commands overshoots psi = 0 back and forth; a rule whose aim jumps with the
    # sign of psi turns that into a limit cycle. The hedge's aim is a continuous function of psi.
    rule = DefenderHedge()
    psis = np.linspace(-0.06, 0.06, 1201)
    aims = np.array([rule.choose(p, 0.25, 18.0, 10.0, 1.0) for p in psis])
    raw = np.array([optimal_breaching(p, 0.25, 18.0, 10.0, 1.0)[0] for p in psis])
    assert np.max(np.abs(np.diff(raw))) > 1.0  # the raw maximiser jumps from one side to the other
    assert np.max(np.abs(np.diff(aims))) < 0.01  # the hedge slides
    assert abs(aims[600]) < 1e-9  # on the surface: straight down the meridian
    assert aims[0] == raw[0] and aims[-1] == raw[-1]  # far enough off the surface: the optimum


def test_hedge_margin_is_scale_invariant():
    for R in (3.0, 30.0, 300.0):
        rule = DefenderHedge()
        assert rule.choose(0.01, 0.25, 1.8 * R, R, 1.0) == pytest.approx(
            DefenderHedge().choose(0.01, 0.25, 18.0, 10.0, 1.0), abs=1e-12
        )
