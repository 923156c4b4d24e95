"""Wind on the vehicles: drag balance angle, gusts, determinism, and the calm case unchanged."""

import math

import numpy as np
import pytest

from sim.dynamics.airframe import GRAVITY_MPS2, load_quad_airframe
from sim.models import make_vehicle
from sim.vehicle import MotionRef
from sim.wind import WindConfig, parse_wind

AF = load_quad_airframe("quad_paper")
HOME = np.array([0.0, 0.0, -10.0])


def tilt_rad(q):
    return math.acos(1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2))


def hover_in(wind, fdm="native", seconds=8.0, chunk=0.02):
    v = make_vehicle("quad", fdm=fdm, wind=wind)
    v.set_armed(True)
    v.reset(HOME)
    v.command(MotionRef(pos_ned_m=HOME))
    for _ in range(round(seconds / chunk)):
        v.step(chunk)
    return v


@pytest.mark.parametrize("fdm", ["native", "jsbsim"])
@pytest.mark.parametrize("wind_ned", [(3.0, 0.0, 0.0), (0.0, -5.0, 0.0)])
def test_steady_wind_drag_balance_angle(fdm, wind_ned):
    v = hover_in(WindConfig(steady_ned_mps=wind_ned), fdm=fdm)
    s = v.state
    u = math.hypot(*wind_ned)
    # body drag on the air velocity -w balanced by the tilted thrust: tan(theta) = c_xy U / (m g)
    expect = math.atan(AF.drag_xy_ns_per_m * u / (AF.mass_kg * GRAVITY_MPS2))
    assert tilt_rad(s.quat_wxyz) == pytest.approx(expect, abs=math.radians(0.01))
    # no integrator: the vehicle sits downwind by the drag over kp (8 cm at 3 m/s)
    th = expect
    drag_n = u * (AF.drag_xy_ns_per_m * math.cos(th) ** 2 + AF.drag_z_ns_per_m * math.sin(th) ** 2)
    offset = s.pos_ned_m[:2] - HOME[:2]
    assert np.linalg.norm(offset) == pytest.approx(drag_n / AF.kp_xy_n_per_m, rel=1e-3)
    assert np.dot(offset, wind_ned[:2]) > 0.0
    assert np.linalg.norm(s.vel_ned_mps) < 1e-4
    assert s.extra["wind_north_mps"] == pytest.approx(wind_ned[0], abs=1e-12)
    assert s.extra["wind_east_mps"] == pytest.approx(wind_ned[1], abs=1e-12)


def test_calm_config_is_bit_identical_to_no_wind():
    a = hover_in(None, seconds=2.0)
    b = hover_in(WindConfig(), seconds=2.0)
    assert np.array_equal(a.state.pos_ned_m, b.state.pos_ned_m)
    assert np.array_equal(a.state.quat_wxyz, b.state.quat_wxyz)


def test_same_seed_same_trajectory_bit_for_bit_and_chunking():
    w = parse_wind("steady=2,1,0;gust=1.5@1s/2s;turb=moderate;seed=9")
    a = hover_in(w, seconds=4.0, chunk=0.02).state
    b = hover_in(w, seconds=4.0, chunk=0.02).state
    c = hover_in(w, seconds=4.0, chunk=0.005).state
    d = hover_in(parse_wind("steady=2,1,0;gust=1.5@1s/2s;turb=moderate;seed=10"), seconds=4.0).state
    for s in (b, c):
        assert np.array_equal(a.pos_ned_m, s.pos_ned_m)
        assert np.array_equal(a.vel_ned_mps, s.vel_ned_mps)
    assert not np.array_equal(a.pos_ned_m, d.pos_ned_m)


def test_jsbsim_turbulent_run_deterministic():
    w = parse_wind("turb=light;seed=3")
    a = hover_in(w, fdm="jsbsim", seconds=2.0).state
    b = hover_in(w, fdm="jsbsim", seconds=2.0).state
    assert np.array_equal(a.pos_ned_m, b.pos_ned_m)


def test_gust_pushes_downwind_and_backends_agree():
    w = parse_wind("gust=0,3,0@0.5s/2s")
    peaks = {}
    for fdm in ("native", "jsbsim"):
        v = make_vehicle("quad", fdm=fdm, wind=w)
        v.set_armed(True)
        v.reset(HOME)
        east = []
        for _ in range(250):
            v.step(0.02)
            east.append(v.state.pos_ned_m[1])
        peaks[fdm] = max(east)
        assert abs(east[-1]) < 0.01  # back home after the gust
    assert peaks["native"] > 0.03
    # same gust shape (native: 100 Hz samples of 1-cos; JSBSim: its cosine-gust at 1 kHz)
    assert peaks["jsbsim"] == pytest.approx(peaks["native"], rel=0.02)


def test_rover_ignores_wind():
    r = make_vehicle("rover", wind=parse_wind("steady=5,0,0"))
    r.set_armed(True)
    r.step(1.0)
    assert np.allclose(r.state.pos_ned_m, 0.0)


def test_jsbsim_own_turbulence_is_weak_at_hover_and_seeded():
    w = parse_wind("jsbturb=moderate;seed=5")
    runs = []
    for _ in range(2):
        v = make_vehicle("quad", fdm="jsbsim", wind=w)
        v.set_armed(True)
        v.reset(HOME)
        winds = []
        for _ in range(100):
            v.step(0.02)
            winds.append([v.state.extra[f"wind_{a}_mps"] for a in ("north", "east", "down")])
        runs.append((v.state.pos_ned_m, np.array(winds)))
    assert np.array_equal(runs[0][0], runs[1][0])
    # JSBSim's Milspec turbulence scales with airspeed: ~0.01 m/s at hover for W20 = 15 m/s
    assert 0.0 < np.max(np.std(runs[0][1], axis=0)) < 0.1
    assert parse_wind("jsbturb=moderate").turbulence_sigma_uvw_mps == (0.0, 0.0, 0.0)
