"""``perimeter-mav identify`` against real perimeter-sim processes: lockstep and realtime, both setpoint forms.

What the fit must find is not known in closed form for the simulated quadrotor, so the checks are the
physics it is built from (docs/sim-physics.md): the reference shaper's acceleration limit is 2.5 m/s^2
(``max_accel_xy_mps2`` of quad_paper) and its effective jerk at least 10 m/s^3; the game's loop adds one
50 ms tick at most; and the fit has to be good (velocity form: fit > 90 %, well above the linear model's).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from perimeter_mav.cli import main
from perimeter_mav.identify import fit
from perimeter_mav.runner.identify import IdentifyConfig, IdentifyError, identify_on

pytestmark = [pytest.mark.loopback, pytest.mark.slow]


def test_lockstep_identification_finds_the_shapers_limits(start_sim) -> None:
    sp = start_sim("--vehicle", "quad", "--autopilot", "ardupilot", "--lockstep")
    run = identify_on(sp.url, IdentifyConfig(), lockstep=True, log=lambda _m: None)
    assert run.profile == "ardupilot-copter" and run.setpoint_form == "velocity" and run.landed is True
    rec = run.record
    assert rec.t_cmd_s.shape[0] == round(51.9 / 0.05) or abs(rec.t_cmd_s.shape[0] - 1038) <= 1
    assert abs(float(rec.t_cmd_s[1] - rec.t_cmd_s[0]) - 0.05) < 1e-9  # one command per lockstep tick
    res = fit(rec)
    m = res.model
    assert res.error.fit_percent > 90.0 and res.error.rms_mps < 0.5 * res.linear_error.rms_mps
    assert m.accel_max_mps2 == pytest.approx(2.5, rel=0.1)
    assert m.jerk_max_mps3 is not None and m.jerk_max_mps3 >= 10.0
    assert 0.0 < m.delay_s <= 0.1 and 0.05 < m.lag_s < 0.25
    # lockstep is deterministic: a second flight gives the same record, bit for bit
    sp2 = start_sim("--vehicle", "quad", "--autopilot", "ardupilot", "--lockstep")
    again = identify_on(sp2.url, IdentifyConfig(), lockstep=True, log=lambda _m: None)
    assert (again.record.vel_ned_mps == rec.vel_ned_mps).all()


def test_cli_realtime_px4_form_writes_the_documented_json(tmp_path: Path, capsys) -> None:
    out = tmp_path / "px4.json"
    rc = main(
        ["identify", "--sim", "native", "--autopilot", "px4", "--speedup", "4", "--json", str(out), "--quiet"]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "model: delay" in text and "model_lag_s = " in text
    d = json.loads(out.read_text())
    assert set(d) >= {"vehicle", "experiment", "model", "fit", "linear", "scenario_toml", "events", "data"}
    assert (
        d["vehicle"]["profile"] == "px4-multicopter" and d["vehicle"]["setpoint_form"] == "position_velocity"
    )
    assert d["vehicle"]["lockstep"] is False and d["vehicle"]["clock_rate"] == pytest.approx(4.0, rel=0.2)
    assert set(d["model"]) == {"lag_s", "delay_s", "accel_max_mps2", "jerk_max_mps3"}
    assert d["experiment"]["settle_s"] == 1.0 and any("still for 1 s" in e for e in d["events"])
    # the position_velocity form also tracks a reference position: after a step the vehicle catches up with
    # it, an overshoot a velocity lag cannot follow (docs/runner.md, "Identifying a vehicle"); still far
    # better than the linear model
    assert d["fit"]["fit_percent"] > 75.0 and d["fit"]["rms_mps"] < d["linear"]["fit"]["rms_mps"]
    assert set(d["fit"]["per_kind"]) == {"hold", "step", "ramp", "turn", "vertical"}
    assert len(d["data"]["t_state_s"]) > len(d["data"]["t_cmd_s"])  # states stream faster than commands


def test_ground_vehicle_is_refused(start_sim) -> None:
    sp = start_sim("--vehicle", "rover", "--autopilot", "ardupilot", "--lockstep")
    with pytest.raises(IdentifyError, match="air vehicles only"):
        identify_on(sp.url, lockstep=True, log=lambda _m: None)
