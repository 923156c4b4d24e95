"""The closed-loop model's simulation against closed-form responses (no shared code with the kernel)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perimeter_mav.closedloop import POINT_MODEL, ClosedLoopModel, ModelError, simulate

V = np.array([0.8, -0.3, 0.2])


def step_response(model: ClosedLoopModel, t_out: np.ndarray) -> np.ndarray:
    """The model's response to the command V issued at t = 0 (before it: 0)."""
    return simulate(model, np.array([0.0]), V[None, :], t_out, t0_s=0.0).vel_mps


def test_pure_lag_and_delay_follow_the_exponential_exactly():
    lag, delay = 0.12, 0.05  # the delay a multiple of the 5 ms step: the switch lands on a step boundary
    t = np.linspace(0.0, 1.5, 301)
    v = step_response(ClosedLoopModel(lag_s=lag, delay_s=delay), t)
    s = np.clip(t - delay, 0.0, None)
    expected = (1.0 - np.exp(-s / lag))[:, None] * V
    np.testing.assert_allclose(v, expected, atol=1e-12)


def test_displacement_is_the_integral_of_the_velocity():
    lag, delay = 0.2, 0.1
    t = np.array([0.0, 0.4, 1.0, 2.0])
    disp = simulate(
        ClosedLoopModel(lag_s=lag, delay_s=delay), np.array([0.0]), V[None, :], t, t0_s=0.0
    ).disp_m
    s = np.clip(t - delay, 0.0, None)
    expected = (s - lag * (1.0 - np.exp(-s / lag)))[:, None] * V  # closed form of the integral
    np.testing.assert_allclose(disp, expected, atol=2e-5)  # trapezoid over 5 ms steps


def test_acceleration_limit_gives_a_ramp():
    amax = 2.0
    model = ClosedLoopModel(lag_s=0.01, accel_max_mps2=amax)
    t = np.array([0.1, 0.2, 0.3])  # |V| = 0.877 m/s: reached after ~0.44 s at 2 m/s^2
    v = step_response(model, t)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), amax * t, rtol=1e-12)
    np.testing.assert_allclose(v / np.linalg.norm(v, axis=1)[:, None], np.tile(V / np.linalg.norm(V), (3, 1)))


def test_jerk_limit_gives_a_parabola_at_the_start():
    jmax = 10.0
    model = ClosedLoopModel(lag_s=0.001, accel_max_mps2=50.0, jerk_max_mps3=jmax)
    h = 0.005
    t = np.array([0.05, 0.1, 0.2])
    speed = np.linalg.norm(step_response(model, t), axis=1)
    # the mean acceleration of step k is k j h, so after n steps v = j h^2 n (n + 1) / 2
    n = np.round(t / h)
    np.testing.assert_allclose(speed, jmax * h * h * n * (n + 1) / 2.0, rtol=1e-9)
    assert np.all(np.abs(speed - 0.5 * jmax * t * t) < jmax * h * t)  # the parabola, to the step


def test_point_model_follows_its_command_at_once():
    t = np.array([0.0, 0.01, 0.5])
    v = simulate(POINT_MODEL, np.array([0.0]), V[None, :], t, t0_s=0.0).vel_mps
    np.testing.assert_allclose(v[1:], np.tile(V, (2, 1)), atol=1e-15)
    assert POINT_MODEL.is_point and POINT_MODEL.horizon_s == 0.0


def test_commands_switch_at_their_delayed_instants():
    model = ClosedLoopModel(delay_s=0.1)  # pure delay: v(t) = u(t - 0.1)
    t_cmd = np.array([0.0, 0.5, 1.0])
    u = np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, -1.0]])
    v = simulate(model, t_cmd, u, np.array([0.05, 0.2, 0.55, 0.65, 1.2]), t0_s=0.0).vel_mps
    np.testing.assert_allclose(v, [[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, -1]], atol=1e-15)


def test_horizon_and_json_round_trip():
    m = ClosedLoopModel(lag_s=0.11, delay_s=0.045, accel_max_mps2=2.5, jerk_max_mps3=None)
    assert m.horizon_s == pytest.approx(0.155)
    assert ClosedLoopModel.from_json(m.to_json()) == m
    with pytest.raises(ModelError, match="unknown model keys"):
        ClosedLoopModel.from_json({"lag_s": 0.1, "gain": 3})


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"lag_s": -0.1}, "lag_s"),
        ({"lag_s": math.nan}, "lag_s"),
        ({"delay_s": 99.0}, "delay_s"),
        ({"accel_max_mps2": 0.0}, "accel_max_mps2"),
        ({"jerk_max_mps3": math.inf}, "jerk_max_mps3"),
        ({"lag_s": True}, "lag_s"),
    ],
)
def test_bad_parameters_name_themselves(kwargs, name):
    with pytest.raises(ModelError, match=name):
        ClosedLoopModel(**kwargs)
