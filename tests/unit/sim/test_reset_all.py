"""reset_all: a vehicle brought back to its start behaves bit for bit like a newly built one."""

import dataclasses

import numpy as np
import pytest

from sim.models import make_vehicle
from sim.vehicle import MotionRef
from sim.wind import parse_wind

WIND = "steady=2,-1,0;gust=1.5@0.5s/1s;turb=moderate;seed=4"
HOME = np.array([3.0, -2.0, 0.0])
YAW = 0.7


def fly(v, seconds=3.0, chunk=0.02):
    """Arm, climb, move with a changed limit, land; every state (and the quad's reference) after each chunk."""
    quad = v.kind == "quad"
    legs = [
        (lambda: v.set_armed(True), 0.4),
        (
            lambda: v.command(
                MotionRef(pos_ned_m=HOME + np.array([0.0, 0.0, -3.0 if quad else 0.0]), yaw_rad=1.0)
            ),
            0.8,
        ),
        (lambda: v.set_param("max_speed_xy_mps" if quad else "max_speed_mps", 1.5), 0.0),
        (lambda: v.command(MotionRef(vel_ned_mps=np.array([1.0, 2.0, 0.0]), yaw_rate_radps=0.3)), 0.8),
        (lambda: v.command(MotionRef(pos_ned_m=HOME + np.array([1.0, 1.0, 0.0]))), 1.0),
    ]
    rows = []
    for action, share in legs:
        action()
        for _ in range(round(share * seconds / chunk)):
            v.step(chunk)
            s = v.state
            row = [s.t_s, *s.pos_ned_m, *s.vel_ned_mps, *s.acc_ned_mps2, *s.quat_wxyz, *s.omega_frd_radps]
            row += [float(s.on_ground), float(s.armed), *(s.extra[k] for k in sorted(s.extra))]
            if quad:
                r = v.reference
                row += [*r.pos_ned_m, *r.vel_ned_mps, *r.acc_ned_mps2, r.yaw_rad]
            rows.append(row)
    return np.array(rows), v.get_params()


CASES = [
    pytest.param({"kind": "quad"}, id="native"),
    pytest.param({"kind": "quad", "wind": WIND}, id="native-wind"),
    pytest.param({"kind": "quad", "fdm": "jsbsim"}, id="jsbsim"),
    pytest.param({"kind": "quad", "fdm": "jsbsim", "wind": WIND + ";jsbturb=light"}, id="jsbsim-wind"),
    pytest.param({"kind": "rover"}, id="rover"),
]


def build(case, **over):
    kw = {**case, **over}
    if isinstance(kw.get("wind"), str):
        kw["wind"] = parse_wind(kw["wind"])
    return make_vehicle(kw.pop("kind"), **kw)


@pytest.mark.parametrize("case", CASES)
def test_reset_all_equals_a_new_vehicle(case):
    fresh = build(case)
    fresh.reset(HOME, YAW)
    expect, params = fly(fresh)

    used = build(case, seed=5)
    fly(used, seconds=1.7)  # time, battery, limits, arming, latch, wind stream: all moved on
    used.set_param("max_accel_xy_mps2" if case["kind"] == "quad" else "max_accel_mps2", 0.7)
    used.reset_all(HOME, YAW, seed=None)
    assert used.t_s == 0.0
    assert not used.state.armed
    assert used.get_params() == build(case).get_params()  # limits back to the airframe's
    assert used.seed == 5
    got, got_params = fly(used)
    assert got_params == params
    assert np.array_equal(got, expect)


@pytest.mark.parametrize("case", [CASES[1], CASES[3]])
def test_reset_all_reseeds_the_wind(case):
    w = parse_wind(case["wind"])
    used = build(case)
    fly(used, seconds=1.0)
    used.reset_all(HOME, YAW, seed=11, wind_seed=99)
    assert used.seed == 11
    assert used.wind == dataclasses.replace(w, seed=99)
    fresh = build(case, wind=dataclasses.replace(w, seed=99), seed=11)
    fresh.reset(HOME, YAW)
    a, _ = fly(used, seconds=1.5)
    b, _ = fly(fresh, seconds=1.5)
    assert np.array_equal(a, b)
    c, _ = fly(build(case), seconds=1.5)  # the original seed flies differently
    assert not np.array_equal(a[:, 1:4], c[:, 1:4])
