"""The JSBSim quad implements the VehicleModel protocol exactly like the native one (same controller)."""

import numpy as np
import pytest

from sim.models import QUAD_PARAMS, make_vehicle
from sim.vehicle import MotionRef


def test_protocol_and_params():
    q = make_vehicle("quad", fdm="jsbsim")
    n = make_vehicle("quad")
    assert q.kind == "quad" and q.physics_dt_s == n.physics_dt_s
    assert q.get_params() == n.get_params()
    assert set(q.get_params()) == set(QUAD_PARAMS)
    q.set_param("max_speed_xy_mps", 3.0)
    assert q.get_params()["max_speed_xy_mps"] == 3.0
    with pytest.raises(KeyError, match="max_speed_xy_mps"):
        q.set_param("WPNAV_SPEED", 1.0)
    with pytest.raises(ValueError):
        q.set_param("max_speed_xy_mps", -1.0)
    s = q.state
    assert set(s.extra) == set(n.state.extra)
    assert s.on_ground and not s.armed
    assert abs(s.pos_ned_m[2]) < 1e-3
    with pytest.raises(ValueError, match="whole number"):
        q.step(0.0005)
    with pytest.raises(ValueError, match="z_ned"):
        q.reset(np.array([0.0, 0.0, 1.0]))


def test_bad_backend_names():
    with pytest.raises(ValueError, match="native"):
        make_vehicle("quad", fdm="jsb")
    with pytest.raises(ValueError, match="quad only"):
        make_vehicle("rover", fdm="jsbsim")


def _fly(q, chunk):
    q.set_armed(True)
    q.command(MotionRef(pos_ned_m=np.array([2.0, -1.0, -3.0]), yaw_rad=0.5))
    for _ in range(round(2.0 / chunk)):
        q.step(chunk)
    return q.state


def test_deterministic_and_chunking_invariant():
    a = _fly(make_vehicle("quad", fdm="jsbsim"), 0.02)
    b = _fly(make_vehicle("quad", fdm="jsbsim"), 0.02)
    c = _fly(make_vehicle("quad", fdm="jsbsim"), 0.1)
    for s in (b, c):
        assert np.array_equal(a.pos_ned_m, s.pos_ned_m)
        assert np.array_equal(a.quat_wxyz, s.quat_wxyz)
        assert a.t_s == s.t_s


def test_takeoff_land_disarm_on_the_gear():
    q = make_vehicle("quad", fdm="jsbsim")
    q.set_armed(True)
    q.command(MotionRef(pos_ned_m=np.array([0.0, 0.0, -2.0])))
    q.step(4.0)
    assert not q.state.on_ground and abs(q.state.pos_ned_m[2] + 2.0) < 0.02
    q.command(MotionRef(pos_ned_m=np.array([0.0, 0.0, 0.0])))
    q.step(5.0)
    s = q.state
    assert s.on_ground
    assert abs(s.pos_ned_m[2]) < 2e-3  # the gear's static deflection is 0.9 mm
    assert max(s.extra[f"rotor{i}_radps"] for i in range(4)) == pytest.approx(
        q.airframe.rotor_speed_min_radps, abs=1.0
    )
    q.set_armed(False)
    q.step(1.0)
    s = q.state
    assert s.on_ground and not s.armed and abs(s.pos_ned_m[2]) < 2e-3
    assert np.linalg.norm(s.vel_ned_mps) < 1e-2


def test_reference_is_shared_controller_state():
    q = make_vehicle("quad", fdm="jsbsim")
    q.set_armed(True)
    q.command(MotionRef(vel_ned_mps=np.array([1.0, 0.0, -0.5])))
    q.step(2.0)
    r = q.reference
    assert r.vel_ned_mps[0] == pytest.approx(1.0, abs=1e-6)
    assert q.state.vel_ned_mps[0] == pytest.approx(1.0, abs=0.1)


def test_bench_function_runs():
    from mission.bench.physics import jsbsim_realtime_factor

    assert jsbsim_realtime_factor(1.0) > 2.0  # ~60-80x on the project VM; a loose floor for shared CI
