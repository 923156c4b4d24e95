"""The same commanded manoeuvres on the native and the JSBSim backend agree.

Tolerances (docs/jsbsim-and-wind.md, "Cross-check"): the two backends share controller, shaper, mixer,
motor model and parameters; they differ in the integrator (RK4 vs JSBSim's Adams-Bashforth 2/3 and Euler
for rotation, O(dt^2) = 1e-6 at 1 kHz), a 1-step (1 ms) force delay in JSBSim, gravity falling with
altitude on JSBSim's planet (3e-6 at 10 m) and the ground model (plastic plane vs spring-damper gear). The
responses are dominated by the shaper's limits, so measured differences are micrometres and < 1 sample of
20 ms in every time metric. The bounds leave ~100x margin for positions and one 20 ms sample for times.
"""

import math

import numpy as np
import pytest

from sim.dynamics.airframe import GRAVITY_MPS2
from sim.jsbsim.crosscheck import MANOEUVRES, SAMPLE_S, fly, step_metrics
from sim.jsbsim.frames import PLANET_RADIUS_M

MASS_KG = 1.8


def g_at(alt_m: float) -> float:
    return GRAVITY_MPS2 * (PLANET_RADIUS_M / (PLANET_RADIUS_M + alt_m)) ** 2


@pytest.fixture(scope="module")
def traces():
    return {m.name: (m, fly("native", m), fly("jsbsim", m)) for m in MANOEUVRES}


def test_hover_thrust_is_mg(traces):
    _, a, b = traces["hover"]
    assert a.thrust_n[-1] == pytest.approx(MASS_KG * GRAVITY_MPS2, rel=1e-6)
    assert b.thrust_n[-1] == pytest.approx(MASS_KG * g_at(10.0), rel=1e-6)
    assert b.thrust_n[-1] == pytest.approx(MASS_KG * GRAVITY_MPS2, rel=1e-5)
    assert np.max(np.abs(b.pos_ned_m - [0.0, 0.0, -10.0])) < 1e-4


@pytest.mark.parametrize("name", [m.name for m in MANOEUVRES if m.name != "hover"])
def test_step_responses_agree(traces, name):
    m, a, b = traces[name]
    # whole trajectories within 5 mm (measured: < 0.1 mm)
    assert np.max(np.abs(a.pos_ned_m - b.pos_ned_m)) < 5e-3
    if m.axis == "yaw":
        ya, yb = np.unwrap(a.yaw_rad), np.unwrap(b.yaw_rad)
        ma = step_metrics(a.t_s, ya, 0.0, math.pi / 2)
        mb = step_metrics(b.t_s, yb, 0.0, math.pi / 2)
        assert abs(mb["final"] - math.pi / 2) < 1e-3
    else:
        i = "ned".index(m.axis)
        tgt = float(m.target.pos_ned_m[i])
        ma = step_metrics(a.t_s, a.pos_ned_m[:, i], m.start_ned_m[i], tgt)
        mb = step_metrics(b.t_s, b.pos_ned_m[:, i], m.start_ned_m[i], tgt)
        assert abs(mb["final"] - tgt) < 0.01
        assert abs(mb["final"] - ma["final"]) < 1e-3
    assert mb["overshoot_pct"] < 2.0
    assert abs(mb["overshoot_pct"] - ma["overshoot_pct"]) < 0.5
    assert abs(mb["rise_10_90_s"] - ma["rise_10_90_s"]) <= SAMPLE_S + 1e-9
    assert abs(mb["settle_2pct_s"] - ma["settle_2pct_s"]) <= SAMPLE_S + 1e-9
    assert mb["settle_2pct_s"] < 5.0


def test_climb_leaves_the_ground_on_both(traces):
    _, a, b = traces["climb_0_to_10m"]
    assert a.on_ground[0] or a.pos_ned_m[0, 2] > -0.05
    assert not b.on_ground[-1] and not a.on_ground[-1]
    assert np.max(np.abs(a.pos_ned_m[:, 2] - b.pos_ned_m[:, 2])) < 5e-3
