"""Ground vehicle: unicycle limits, point-to-point driving, velocity following, determinism."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim.models import make_vehicle
from sim.vehicle import MotionRef

FAST = settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def drive(r, seconds, dt=0.01):
    n = round(seconds / dt)
    pos = np.empty((n, 3))
    speed = np.empty(n)
    yaw_rate = np.empty(n)
    yaw = np.empty(n)
    for i in range(n):
        r.step(dt)
        s = r.state
        pos[i] = s.pos_ned_m
        speed[i] = s.extra["speed_mps"]
        yaw_rate[i] = s.omega_frd_radps[2]
        w, _, _, z = s.quat_wxyz
        yaw[i] = 2 * math.atan2(z, w)
    return pos, speed, yaw_rate, yaw


@FAST
@given(
    north=st.floats(-40.0, 40.0),
    east=st.floats(-40.0, 40.0),
    yaw0=st.floats(-math.pi, math.pi),
    vmax=st.floats(0.5, 4.0),
    amax=st.floats(0.3, 3.0),
    rmax=st.floats(0.3, 3.0),
)
def test_rover_reaches_point_within_limits(north, east, yaw0, vmax, amax, rmax):
    r = make_vehicle(
        "rover", params={"max_speed_mps": vmax, "max_accel_mps2": amax, "max_yaw_rate_radps": rmax}
    )
    r.reset(np.zeros(3), yaw_rad=yaw0)
    r.set_armed(True)
    target = np.array([north, east, 0.0])
    r.command(MotionRef(pos_ned_m=target))
    dist = math.hypot(north, east)
    t_max = dist / vmax + 2 * vmax / amax + 2 * math.pi / rmax + 15.0
    pos, speed, yaw_rate, _ = drive(r, t_max, dt=0.02)
    assert np.all(pos[:, 2] == 0.0)
    assert np.abs(speed).max() <= vmax + 1e-9
    assert np.abs(yaw_rate).max() <= rmax + 1e-9
    dv = np.diff(np.concatenate([[0.0], speed])) / 0.02
    assert np.abs(dv).max() <= amax * (1 + 1e-9) + 1e-9
    assert np.linalg.norm(pos[-1] - target) <= r.airframe.arrive_radius_m + 0.01
    assert abs(speed[-1]) < 1e-9  # stopped there


def test_rover_acceleration_limit_at_physics_rate():
    r = make_vehicle("rover")
    r.set_armed(True)
    r.command(MotionRef(vel_ned_mps=np.array([5.0, 0.0, 0.0])))
    _, speed, _, _ = drive(r, 4.0, dt=0.001)
    dv = np.diff(speed) / 0.001
    assert dv.max() <= 1.0 + 1e-6
    assert speed[-1] == pytest.approx(2.0)  # clamped at max_speed_mps
    assert speed[999] == pytest.approx(1.0, abs=2e-3)  # 1 m/s^2 for 1 s


def test_rover_follows_velocity_heading_and_speed():
    r = make_vehicle("rover")
    r.set_armed(True)
    r.command(MotionRef(vel_ned_mps=np.array([1.0, 1.0, -3.0])))
    pos, speed, _, yaw = drive(r, 8.0)
    assert yaw[-1] == pytest.approx(math.pi / 4, abs=1e-3)
    assert speed[-1] == pytest.approx(math.sqrt(2), abs=1e-6)
    v = r.state.vel_ned_mps
    assert v == pytest.approx([1.0, 1.0, 0.0], abs=1e-3)
    assert np.all(pos[:, 2] == 0.0)


def test_rover_turns_in_place_to_yaw_and_brakes_when_disarmed():
    r = make_vehicle("rover")
    r.set_armed(True)
    r.command(MotionRef(yaw_rad=-2.0))
    pos, _, yaw_rate, yaw = drive(r, 5.0)
    assert yaw[-1] == pytest.approx(-2.0, abs=0.01)
    assert np.abs(pos).max() == 0.0
    assert np.abs(yaw_rate).max() <= 1.5 + 1e-9
    r.command(MotionRef(vel_ned_mps=np.array([0.0, -2.0, 0.0])))
    r.step(5.0)
    r.set_armed(False)
    _, speed, _, _ = drive(r, 3.0)
    assert speed[-1] == 0.0
    assert not r.state.armed and r.state.on_ground


def test_rover_runs_are_bit_identical():
    def trace():
        r = make_vehicle("rover")
        r.set_armed(True)
        out = []
        for target in ([10.0, 3.0, 0.0], [-4.0, 8.0, 0.0]):
            r.command(MotionRef(pos_ned_m=np.array(target)))
            for _ in range(500):
                r.step(0.02)
                s = r.state
                out.append(np.concatenate([s.pos_ned_m, s.vel_ned_mps, s.acc_ned_mps2, s.quat_wxyz]))
        return np.array(out)

    assert np.array_equal(trace(), trace())


def test_rover_set_param_takes_effect():
    r = make_vehicle("rover")
    r.set_armed(True)
    r.set_param("max_speed_mps", 0.5)
    r.command(MotionRef(pos_ned_m=np.array([20.0, 0.0, 0.0])))
    _, speed, _, _ = drive(r, 5.0)
    assert speed.max() == pytest.approx(0.5)
