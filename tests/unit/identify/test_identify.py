"""Identification: the excitation program and the fit, on data from an independent plant.

The plant here is written out in the test (explicit Euler at 0.5 ms, the limits applied as a first-order
acceleration slew), not the model's kernel: the fit has to find the parameters of a system it did not
generate itself.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from perimeter_mav.identify import Record, command_at, excitation, fit, program_duration_s

DT = 0.05  # the game's loop


def plant(t_cmd, u_cmd, *, delay, lag, amax=math.inf, jmax=math.inf, t_end, h=0.0005):
    """Velocity every 50 ms of a vehicle following ``u_cmd`` (held from ``t_cmd``) with these dynamics."""
    v = np.zeros(3)
    a = np.zeros(3)
    out_t, out_v = [], []
    n_out = 0
    for k in range(round(t_end / h) + 1):
        t = k * h
        if t >= n_out * DT - 1e-9:
            out_t.append(n_out * DT)
            out_v.append(v.copy())
            n_out += 1
        j = np.searchsorted(t_cmd, t - delay + 1e-12, side="right") - 1
        u = u_cmd[j] if j >= 0 else np.zeros(3)
        a_des = (u - v) / lag
        n = np.linalg.norm(a_des)
        if n > amax:
            a_des *= amax / n
        da = a_des - a
        nd = np.linalg.norm(da)
        if nd > jmax * h:
            da *= jmax * h / nd
        a = a + da
        v = v + a * h
    return np.array(out_t), np.array(out_v)


def record_of(delay, lag, amax=math.inf, jmax=math.inf, noise=0.0, seed=1):
    segs = excitation(1.0)
    duration = program_duration_s(segs)
    n = round(duration / DT)
    t_cmd = np.arange(n) * DT
    cmds = [command_at(segs, t) for t in t_cmd]
    u = np.array([c[0] for c in cmds])
    seg = np.array([c[1] for c in cmds], dtype=np.int64)
    ts, vs = plant(t_cmd, u, delay=delay, lag=lag, amax=amax, jmax=jmax, t_end=duration + 1.0)
    vs = vs + np.random.default_rng(seed).normal(0.0, noise, vs.shape)
    pos = np.cumsum(vs, axis=0) * DT
    return Record(t_cmd, u, seg, ts, vs, pos, tuple(s.kind for s in segs))


def test_program_returns_to_its_start_and_covers_every_kind():
    segs = excitation(1.0)
    duration = program_duration_s(segs)
    t = np.arange(0.0, duration, 0.001)
    disp = np.sum([command_at(segs, x)[0] for x in t], axis=0) * 0.001
    assert np.linalg.norm(disp) < 0.05  # m: the vehicle ends where it began
    assert {s.kind for s in segs} == {"hold", "step", "ramp", "turn", "vertical"}
    speeds = [np.linalg.norm(command_at(segs, x)[0]) for x in t]
    assert max(speeds) == pytest.approx(1.0)  # never faster than the game's speed
    assert command_at(segs, duration + 1.0)[1] == len(segs)
    assert {s.kind for s in excitation(1.0, climb=False)} == {"hold", "step", "ramp", "turn"}


def test_fit_finds_a_pure_lag_and_delay():
    rec = record_of(delay=0.06, lag=0.15)
    res = fit(rec)
    assert res.linear_model.delay_s == pytest.approx(0.06, abs=0.004)
    assert res.linear_model.lag_s == pytest.approx(0.15, rel=0.03)
    assert res.error.fit_percent > 99.0
    assert res.error.rms_mps < 0.005


def test_fit_finds_the_limits_of_a_limited_loop():
    rec = record_of(delay=0.045, lag=0.1, amax=2.5, jmax=15.0, noise=0.005)
    res = fit(rec)
    m = res.model
    # a jerk-limited start looks partly like a delay: delay and lag trade against the jerk limit, their
    # sum (the horizon the predictive strategy uses) is what the data pin down
    assert m.horizon_s == pytest.approx(0.145, abs=0.005)
    assert m.delay_s == pytest.approx(0.045, abs=0.015)
    assert m.lag_s == pytest.approx(0.1, rel=0.15)
    assert m.accel_max_mps2 == pytest.approx(2.5, rel=0.1)
    assert m.jerk_max_mps3 == pytest.approx(15.0, rel=0.3)
    assert res.error.rms_mps < 0.01  # about the measurement noise
    assert res.error.rms_mps < 0.5 * res.linear_error.rms_mps  # the limits matter on these steps
    assert set(res.per_kind) == {"hold", "step", "ramp", "turn", "vertical"}


def test_record_json_round_trip_and_shape_errors():
    rec = record_of(delay=0.05, lag=0.1)
    back = Record.from_json(rec.to_json())
    np.testing.assert_array_equal(back.vel_ned_mps, rec.vel_ned_mps)
    assert back.segment_kinds == rec.segment_kinds
    with pytest.raises(ValueError, match="too short"):
        Record(rec.t_cmd_s[:1], rec.cmd_vel_ned_mps[:1], rec.cmd_segment[:1], rec.t_state_s,
               rec.vel_ned_mps, rec.pos_ned_m, rec.segment_kinds)  # fmt: skip
