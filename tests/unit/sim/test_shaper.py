"""The reference shaper alone: limits hold exactly and position targets are reached without overshoot."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.control import position as shp

DT = 0.002


def limits(vxy, vup, vdn, axy, az, jerk):
    return shp.limits_vector(
        max_speed_xy_mps=vxy,
        max_speed_up_mps=vup,
        max_speed_down_mps=vdn,
        max_accel_xy_mps2=axy,
        max_accel_z_mps2=az,
        max_yaw_rate_radps=1.5,
        shaper_kpos_xy_per_s=2.0,
        shaper_kpos_z_per_s=2.0,
        shaper_kvel_per_s=8.0,
        max_jerk_xy_mps3=jerk,
        max_jerk_z_mps3=jerk,
        max_yaw_accel_radps2=3.0,
    )


def shape(lim, target, seconds):
    s = np.zeros(shp.N_S)
    shp.shaper_reset(s, np.array([0.0, 0.0, -50.0]), 0.0, False)
    s[shp.T_POS : shp.T_POS + 3] = target
    out = np.empty((round(seconds / DT), 12))
    for i in range(out.shape[0]):
        shp.shaper_step(s, lim, DT)
        out[i] = s[[0, 1, 2, 3, 4, 5, 6, 7, 8, shp.S_JERK, shp.S_JERK + 1, shp.S_JERK + 2]]
    return out


@settings(max_examples=40, deadline=None)
@given(
    vxy=st.floats(0.5, 12.0),
    vup=st.floats(0.5, 5.0),
    vdn=st.floats(0.5, 5.0),
    axy=st.floats(0.5, 6.0),
    az=st.floats(0.5, 6.0),
    jerk=st.floats(2.0, 40.0),
    north=st.floats(-60.0, 60.0),
    east=st.floats(-60.0, 60.0),
    dz=st.floats(-30.0, 30.0),
)
def test_shaped_reference_respects_limits_and_does_not_overshoot(
    vxy, vup, vdn, axy, az, jerk, north, east, dz
):
    lim = limits(vxy, vup, vdn, axy, az, jerk)
    target = np.array([north, east, -50.0 + dz])
    dist = math.hypot(north, east)
    t_end = dist / vxy + abs(dz) / min(vup, vdn) + 2 * (vxy / axy + max(vup, vdn) / az) + 4 * axy / jerk + 8.0
    r = shape(lim, target, t_end)
    eps = 1e-9
    assert np.hypot(r[:, 3], r[:, 4]).max() <= vxy * (1 + eps)
    assert r[:, 5].min() >= -vup * (1 + eps) and r[:, 5].max() <= vdn * (1 + eps)
    assert np.hypot(r[:, 6], r[:, 7]).max() <= axy * (1 + eps)
    assert np.abs(r[:, 8]).max() <= az * (1 + eps)
    # the jerk limit in force is max(max_jerk, 2 x max_accel / s)
    assert np.hypot(r[:, 9], r[:, 10]).max() <= max(jerk, 2 * axy) * (1 + eps)
    assert np.abs(r[:, 11]).max() <= max(jerk, 2 * az) * (1 + eps)
    if dist > 1e-3:
        along = (r[:, 0] * north + r[:, 1] * east) / dist
        assert along.max() <= dist + 1e-6
    if abs(dz) > 1e-3:
        assert ((r[:, 2] + 50.0) * np.sign(dz)).max() <= abs(dz) + 1e-6
    assert np.linalg.norm(r[-1, :3] - target) < 0.01
    assert np.linalg.norm(r[-1, 3:6]) < 0.02
