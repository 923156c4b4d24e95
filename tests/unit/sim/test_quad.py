"""Quadrotor physics and control, checked against physics (not recorded numbers)."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim.dynamics.airframe import GRAVITY_MPS2
from sim.models import make_vehicle
from sim.vehicle import MotionRef

G = GRAVITY_MPS2
FAST = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def hovering(params=None, alt_m=10.0):
    q = make_vehicle("quad", params=params)
    q.set_armed(True)
    q.reset(np.array([0.0, 0.0, -alt_m]))
    q.step(1.0)
    return q


def run(q, seconds, dt=0.01):
    """Step ``q`` and return (t, pos, vel, omega_z, quat) sampled every dt."""
    n = round(seconds / dt)
    t = np.empty(n)
    pos = np.empty((n, 3))
    vel = np.empty((n, 3))
    quat = np.empty((n, 4))
    omega = np.empty((n, 3))
    for i in range(n):
        q.step(dt)
        s = q.state
        t[i], pos[i], vel[i], quat[i], omega[i] = (
            s.t_s,
            s.pos_ned_m,
            s.vel_ned_mps,
            s.quat_wxyz,
            s.omega_frd_radps,
        )
    return t, pos, vel, omega, quat


def energy_j(q):
    s = q.state
    af = q.airframe
    j = np.array([af.inertia_xx_kgm2, af.inertia_yy_kgm2, af.inertia_zz_kgm2])
    w = s.omega_frd_radps
    return af.mass_kg * (0.5 * s.vel_ned_mps @ s.vel_ned_mps - G * s.pos_ned_m[2]) + 0.5 * w @ (j * w)


def test_hover_thrust_equals_weight():
    q = hovering()
    q.step(4.0)
    s = q.state
    w = np.array([s.extra[f"rotor{i}_radps"] for i in range(4)])
    thrust = q.airframe.thrust_coeff_n_per_radps2 * np.sum(w**2)
    assert thrust == pytest.approx(q.airframe.mass_kg * G, rel=0.005)
    assert s.extra["thrust_n"] == pytest.approx(thrust)
    assert np.allclose(s.pos_ned_m, [0, 0, -10], atol=1e-3)
    assert np.allclose(w, w[0], rtol=1e-3)  # symmetric hover: no net moment
    assert not s.on_ground and s.armed


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_5m_step_overshoot_and_settling(axis):
    """Documented bound (docs/sim-physics.md): overshoot < 2 % of the step, 2 % band within 4.5 s."""
    q = hovering()
    target = np.array([0.0, 0.0, -10.0])
    step = -5.0 if axis == 2 else 5.0  # climb 5 m for the vertical case
    target[axis] += step
    q.command(MotionRef(pos_ned_m=target))
    t, pos, *_ = run(q, 8.0)
    start = target[axis] - step
    progress = (pos[:, axis] - start) / step
    assert progress.max() < 1.02
    outside = np.nonzero(np.abs(progress - 1.0) > 0.02)[0]
    settle_s = t[outside[-1] + 1] - t[0] if outside.size else 0.0
    assert settle_s < 4.5
    others = [i for i in range(3) if i != axis]
    assert np.abs(pos[:, others] - target[others]).max() < 0.05


def test_descent_step_no_overshoot():
    q = hovering()
    q.command(MotionRef(pos_ned_m=np.array([0.0, 0.0, -5.0])))
    _, pos, vel, *_ = run(q, 8.0)
    assert pos[:, 2].max() < -5.0 + 0.1
    assert vel[:, 2].max() <= 1.5 * 1.02


@FAST
@given(
    vmax=st.floats(1.0, 10.0),
    amax=st.floats(1.0, 4.0),
    heading=st.floats(-math.pi, math.pi),
    dist=st.floats(15.0, 60.0),
)
def test_horizontal_speed_limit_holds_and_far_target_is_reached(vmax, amax, heading, dist):
    q = hovering({"max_speed_xy_mps": vmax, "max_accel_xy_mps2": amax})
    target = np.array([dist * math.cos(heading), dist * math.sin(heading), -10.0])
    q.command(MotionRef(pos_ned_m=target))
    t_cruise = dist / vmax + 2 * vmax / amax + 6.0
    _, pos, vel, _, quat = run(q, t_cruise, dt=0.02)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    assert speed.max() <= vmax * 1.02
    jerk = q.airframe.max_jerk_xy_mps3
    if dist > vmax**2 / (2 * amax) + vmax**2 / (1.8 * amax) + 2 * vmax * amax / jerk + 1.0:
        assert speed.max() >= vmax * 0.98  # it does cruise at the limit
    along = (pos[:, :2] @ target[:2]) / dist
    assert along.max() <= dist * 1.02  # no overshoot
    assert np.linalg.norm(pos[-1] - target) < 0.05
    assert np.abs(np.linalg.norm(quat, axis=1) - 1.0).max() < 1e-9


def test_vertical_speed_limits_hold():
    q = make_vehicle("quad", params={"max_speed_up_mps": 2.0, "max_speed_down_mps": 1.0})
    q.set_armed(True)
    q.command(MotionRef(pos_ned_m=np.array([0.0, 0.0, -30.0])))
    _, pos, vel, *_ = run(q, 20.0, dt=0.02)
    assert vel[:, 2].min() >= -2.0 * 1.02
    assert vel[:, 2].min() <= -2.0 * 0.98
    assert pos[-1, 2] == pytest.approx(-30.0, abs=0.05)
    q.command(MotionRef(pos_ned_m=np.array([0.0, 0.0, -5.0])))
    _, pos, vel, *_ = run(q, 30.0, dt=0.02)
    assert vel[:, 2].max() <= 1.0 * 1.02
    assert pos[-1, 2] == pytest.approx(-5.0, abs=0.05)


def test_velocity_refs_are_flown_and_clamped():
    q = hovering()
    q.command(MotionRef(vel_ned_mps=np.array([3.0, 4.0, 0.0])))
    _, pos, vel, *_ = run(q, 6.0)
    assert np.allclose(vel[-1], [3.0, 4.0, 0.0], atol=0.02)
    assert np.abs(pos[:, 2] + 10.0).max() < 0.1
    q.command(MotionRef(vel_ned_mps=np.array([20.0, 0.0, -10.0])))
    _, _, vel, *_ = run(q, 8.0)
    assert np.hypot(vel[:, 0], vel[:, 1]).max() <= 5.0 * 1.02
    assert vel[-1, 0] == pytest.approx(5.0, abs=0.05)
    assert vel[:, 2].min() >= -2.5 * 1.02
    assert vel[-1, 2] == pytest.approx(-2.5, abs=0.05)
    q.command(MotionRef())  # empty ref: brake and hold
    _, pos, vel, *_ = run(q, 8.0)
    assert np.linalg.norm(vel[-1]) < 0.01
    assert np.linalg.norm(pos[-1] - pos[-50]) < 0.01


def test_acceleration_ref_feeds_forward():
    q = hovering()
    q.command(MotionRef(acc_ned_mps2=np.array([1.0, 0.0, 0.0])))
    _, _, vel, *_ = run(q, 2.0)
    assert vel[-1, 0] == pytest.approx(2.0, abs=0.15)
    _, _, vel, *_ = run(q, 6.0)
    assert vel[:, 0].max() <= 5.0 * 1.02  # capped at the speed limit
    assert vel[-1, 0] == pytest.approx(5.0, abs=0.05)


def test_position_with_velocity_feed_forward_tracks_a_moving_point():
    q = hovering()
    q.command(MotionRef(pos_ned_m=np.array([0.0, 0.0, -10.0]), vel_ned_mps=np.array([0.0, 2.0, 0.0])))
    _, pos, vel, *_ = run(q, 10.0)
    assert vel[-1, 1] == pytest.approx(2.0, abs=0.02)
    assert pos[-1, 1] == pytest.approx(20.0, abs=0.3)


def test_yaw_target_and_yaw_rate_limit():
    q = hovering()
    q.command(MotionRef(pos_ned_m=np.array([0.0, 0.0, -10.0]), yaw_rad=2.5))
    _, pos, _, omega, quat = run(q, 6.0)
    w, x, y, z = quat[-1]
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert yaw == pytest.approx(2.5, abs=0.01)
    assert np.abs(omega[:, 2]).max() <= 1.5 * 1.05
    assert np.abs(pos - np.array([0.0, 0.0, -10.0])).max() < 0.05
    q.command(MotionRef(yaw_rate_radps=-1.0))
    _, _, _, omega, _ = run(q, 3.0)
    assert omega[-1, 2] == pytest.approx(-1.0, abs=0.02)


def test_quaternion_stays_unit_in_aggressive_flight():
    q = hovering({"max_accel_xy_mps2": 6.0, "max_speed_xy_mps": 12.0, "max_yaw_rate_radps": 3.0})
    for k, target in enumerate([[30.0, 0.0, -10.0], [0.0, 25.0, -3.0], [-20.0, -20.0, -15.0]]):
        q.command(MotionRef(pos_ned_m=np.array(target), yaw_rate_radps=3.0 * (-1) ** k))
        *_, quat = run(q, 6.0, dt=0.005)
        assert np.abs(np.linalg.norm(quat, axis=1) - 1.0).max() < 1e-9


def test_free_fall_matches_g_t2_over_2_without_drag():
    q = make_vehicle("quad", params={"drag_xy_ns_per_m": 0.0, "drag_z_ns_per_m": 0.0})
    q.reset(np.array([3.0, -2.0, -100.0]), yaw_rad=0.7)  # disarmed, at rest, rotors stopped
    t0 = q.state.t_s
    t, pos, vel, *_ = run(q, 4.0)
    tt = t - t0
    assert np.allclose(pos[:, 2], -100.0 + 0.5 * G * tt**2, atol=1e-9, rtol=0)
    assert np.allclose(vel[:, 2], G * tt, atol=1e-9, rtol=0)
    assert np.allclose(pos[:, :2], [3.0, -2.0], atol=1e-12)


@FAST
@given(
    vx=st.floats(-5.0, 5.0),
    vy=st.floats(-5.0, 5.0),
    climb=st.floats(-2.0, 2.0),
    yaw_rate=st.floats(-1.5, 1.5),
)
def test_energy_conserved_without_drag_and_dissipated_with_it(vx, vy, climb, yaw_rate):
    for drag in (0.0, 1.0):
        params = {"drag_xy_ns_per_m": drag, "drag_z_ns_per_m": drag, "drag_rot_nm_per_radps": 0.01 * drag}
        q = hovering(params, alt_m=200.0)
        q.command(MotionRef(vel_ned_mps=np.array([vx, vy, climb]), yaw_rate_radps=yaw_rate))
        q.step(1.5)
        q.set_armed(False)
        q.step(0.7)  # rotors spin down (20 motor time constants): thrust ~ e^-40
        e = [energy_j(q)]
        for _ in range(100):
            q.step(0.02)
            e.append(energy_j(q))
        e = np.array(e)
        assert q.state.pos_ned_m[2] < -50.0  # still in free flight
        if drag == 0.0:
            assert np.abs(e - e[0]).max() < 1e-7 * abs(e[0])
        else:
            assert np.all(np.diff(e) <= 1e-9 * abs(e[0]))
            assert e[-1] < e[0]


def test_sits_on_ground_when_disarmed_and_when_idle():
    q = make_vehicle("quad")
    for armed in (False, True):
        q.set_armed(armed)
        _, pos, vel, omega, quat = run(q, 3.0)
        s = q.state
        assert s.on_ground
        assert np.all(pos == 0.0) and np.all(vel == 0.0) and np.all(omega == 0.0)
        assert np.allclose(quat, [1.0, 0.0, 0.0, 0.0])


def test_takeoff_climb_and_land_never_below_ground():
    q = make_vehicle("quad")
    q.set_armed(True)
    q.command(MotionRef(pos_ned_m=np.array([0.0, 0.0, -8.0])))
    _, pos, vel, *_ = run(q, 8.0)
    assert pos[-1, 2] == pytest.approx(-8.0, abs=0.05)
    assert vel[:, 2].min() >= -2.5 * 1.02
    q.command(MotionRef(pos_ned_m=np.array([0.0, 0.0, 0.0])))
    _, pos, vel, *_ = run(q, 10.0, dt=0.001)
    assert pos[:, 2].max() <= 0.0
    assert q.state.on_ground
    assert vel[:, 2].max() <= 1.5 * 1.02
    touchdown = np.argmax(pos[:, 2] >= 0.0)
    # no bounce: the contact removes the downward velocity; the rotors' lag may hold thrust above weight
    # for a millisecond or two after touchdown (land detected, spooling down), which lifts it < 0.1 mm
    assert pos[touchdown:, 2].min() > -1e-4
    assert np.all(pos[touchdown + 100 :, 2] == 0.0)
    # and it takes off again when given a target above the ground
    q.command(MotionRef(pos_ned_m=np.array([0.0, 0.0, -2.0])))
    _, pos, *_ = run(q, 4.0)
    assert pos[-1, 2] == pytest.approx(-2.0, abs=0.05)


@FAST
@given(alt=st.floats(0.5, 30.0), vx=st.floats(-5.0, 5.0), vz=st.floats(-2.0, 1.5))
def test_disarmed_drop_lands_without_sinking_or_bouncing(alt, vx, vz):
    q = hovering(alt_m=alt)
    q.command(MotionRef(vel_ned_mps=np.array([vx, 0.0, vz])))
    q.step(0.3)
    q.set_armed(False)
    _, pos, vel, _, quat = run(q, math.sqrt(2 * (alt + 10) / G) + 2.0, dt=0.002)
    assert pos[:, 2].max() <= 0.0
    first = np.argmax(pos[:, 2] >= 0.0)
    assert pos[first, 2] == 0.0
    assert np.all(pos[first:, 2] == 0.0)
    assert np.all(vel[first:] == 0.0)
    assert q.state.on_ground
    assert np.allclose(np.abs(quat[-1, [1, 2]]), 0.0)


def test_low_altitude_intruder_quad_holds_height():
    q = make_vehicle("quad")
    q.reset(np.array([0.0, 0.0, 0.0]))
    q.set_armed(True)
    q.command(MotionRef(pos_ned_m=np.array([0.0, 0.0, -1.0])))
    q.step(3.0)
    q.command(MotionRef(pos_ned_m=np.array([30.0, 10.0, -1.0])))
    _, pos, *_ = run(q, 12.0)
    assert np.abs(pos[:, 2] + 1.0).max() < 0.1
    assert np.linalg.norm(pos[-1] - [30.0, 10.0, -1.0]) < 0.05
    assert not q.state.on_ground


def test_battery_voltage_drops_with_use():
    q = hovering()
    v0 = q.state.extra["battery_v"]
    q.step(30.0)
    s = q.state
    assert 13.0 < s.extra["battery_v"] < v0 <= 16.8
    assert s.extra["battery_used_mah"] > 0.0


def _trace(physics_hz, control_hz):
    q = make_vehicle("quad", physics_hz=physics_hz, params={"control_hz": control_hz})
    q.set_armed(True)
    out = []
    for k, target in enumerate([[0, 0, -5.0], [10, -3, -6.0], [2, 8, -2.0]]):
        q.command(MotionRef(pos_ned_m=np.array(target), yaw_rad=0.5 * k))
        for _ in range(350):
            q.step(0.02)
            s = q.state
            out.append(
                np.concatenate([s.pos_ned_m, s.vel_ned_mps, s.acc_ned_mps2, s.quat_wxyz, s.omega_frd_radps])
            )
    return np.array(out), q


def test_runs_are_bit_identical():
    a, qa = _trace(1000.0, 500.0)
    b, qb = _trace(1000.0, 500.0)
    assert np.array_equal(a, b)
    assert qa.state.extra == qb.state.extra


@pytest.mark.parametrize(("physics_hz", "control_hz"), [(500.0, 500.0), (2000.0, 250.0), (1000.0, 1000.0)])
def test_other_rates_fly_the_same_mission(physics_hz, control_hz):
    a, _ = _trace(physics_hz, control_hz)
    assert np.linalg.norm(a[-1, :3] - [2, 8, -2.0]) < 0.05


def test_step_must_be_whole_physics_steps():
    q = make_vehicle("quad")
    with pytest.raises(ValueError, match="whole number"):
        q.step(0.0105)
    q.step(0.0)
    assert q.state.t_s == 0.0


def test_velocity_descent_lands_and_latches_idle():
    """LAND-mode style: a descent-rate reference until touchdown, then it stays down at idle."""
    q = hovering(alt_m=3.0)
    for _ in range(400):
        q.command(MotionRef(vel_ned_mps=np.array([0.0, 0.0, 0.7]), yaw_rad=0.0))
        q.step(0.02)
        assert q.state.pos_ned_m[2] <= 0.0
    s = q.state
    assert s.on_ground
    idle = q.airframe.rotor_speed_min_radps
    assert all(s.extra[f"rotor{i}_radps"] == pytest.approx(idle, rel=1e-3) for i in range(4))


@pytest.mark.parametrize("kind", ["quad", "rover"])
def test_chunking_of_step_does_not_change_the_result(kind):
    def final(chunk_s):
        v = make_vehicle(kind)
        v.set_armed(True)
        for target in ([6.0, -2.0, -4.0], [0.0, 0.0, 0.0]):
            v.command(MotionRef(pos_ned_m=np.array(target)))
            for _ in range(round(6.0 / chunk_s)):
                v.step(chunk_s)
        s = v.state
        return np.concatenate([s.pos_ned_m, s.vel_ned_mps, s.quat_wxyz, s.omega_frd_radps, [s.t_s]])

    a = final(0.02)
    assert np.array_equal(a, final(0.001))
    assert np.array_equal(a, final(0.5))
