"""Identification and the predictive defender on real ArduPilot SITL (PMAV_ARDUPILOT_SITL) and PX4 SIH
(PMAV_PX4_SITL); skipped with a reason without a build.

Bars: the identified closed loop fits (> 85 %) and is slower than perimeter-sim's (ArduCopter's defaults:
WPNAV_ACCEL 2.5 m/s^2, PSC_JERK_XY 5 m/s^3, the EKF and a realtime link; measured horizon 0.5 s); the
predictive defender, planning on it, wins the comparison game it is given and reaches the base no later
than the optimal defender does.
"""

from __future__ import annotations

import dataclasses

import pytest

from mission.experiments import compare
from mission.experiments.runs import execute, scenario_for
from perimeter_mav.closedloop import ClosedLoopModel
from perimeter_mav.identify import evaluate, fit
from perimeter_mav.runner.identify import IdentifyConfig, identify_on
from perimeter_mav.runner.sitl import free_instance, start_ardupilot, start_px4

pytestmark = [pytest.mark.sitl, pytest.mark.slow]
HOME = (-35.363261, 149.165230, 584.0)


def test_identify_arducopter_sitl(ardupilot_build, sitl_procs) -> None:
    home = f"{HOME[0]:.9f},{HOME[1]:.9f},{HOME[2]:.3f},0"
    p = start_ardupilot("vehicle", ardupilot_build, vehicle="copter", instance=free_instance(), home=home,
                        speedup=5.0, sysid=1)  # fmt: skip
    sitl_procs.append(p)
    run = identify_on(p.url, IdentifyConfig(), log=lambda _m: None)
    assert run.profile == "ardupilot-copter" and run.setpoint_form == "velocity" and run.landed is True
    res = fit(run.record)
    assert res.error.fit_percent > 85.0 and res.error.rms_mps < res.linear_error.rms_mps
    assert 0.3 < res.model.horizon_s < 0.8
    assert res.model.accel_max_mps2 is not None and 1.0 < res.model.accel_max_mps2 < 4.0


def test_identify_px4_sih(px4_build, sitl_procs) -> None:
    p = start_px4("vehicle", px4_build, model="quad", instance=0, home=HOME, speedup=1.0)
    sitl_procs.append(p)
    run = identify_on(p.url, IdentifyConfig(), log=lambda _m: None)
    assert run.profile == "px4-multicopter" and run.setpoint_form == "position_velocity"
    res = fit(run.record)
    # SIH's hover wanders from run to run (its estimator: heading swings of 5-25 degrees, 0.3-0.8 m/s for tens
    # of seconds; docs/runner.md, "Identifying a vehicle"): twelve runs fitted 53.4-67.7 %, a vehicle doing each
    # command at once 39-49 % on the same records (13-26 points less), horizons 0.33-0.59 s. Commands stamped
    # 0.4 s early or 0.5 s late fail it (a recorded run refitted so: horizon 0.90 s; 3 points above the
    # instant vehicle)
    instant = evaluate(ClosedLoopModel(lag_s=0.0, delay_s=0.0), run.record)
    assert res.error.fit_percent > 50.0 and res.error.fit_percent > instant.fit_percent + 8.0
    assert 0.25 < res.model.horizon_s < 0.8 and res.error.rms_mps <= res.linear_error.rms_mps
    assert any("still for 1 s" in e for e in run.events) and run.landed is True


@pytest.mark.parametrize("config", ["C4"])
def test_predictive_beside_optimal_on_arducopter_sitl(ardupilot_build, tmp_path, config) -> None:
    rows = {}
    specs = compare.specs(
        "sitl", 1, configs=[config], readings=["defender_base"], strategies=["optimal", "predictive"]
    )
    for spec in specs:
        spec = dataclasses.replace(spec, sitl_dir=str(ardupilot_build.root), speedup=5.0)
        assert scenario_for(spec).defender_strategy == spec.strategy
        rows[spec.strategy] = execute(spec, str(tmp_path))
    for r in rows.values():
        assert r["status"] == "ok", r.get("error")
        assert r["winner"] == "defender"
    opt, pred = rows["optimal"], rows["predictive"]
    assert pred["scn_model_lag_s"] > 0.2  # ArduCopter's identified loop
    assert pred["t_defender_base_s"] <= opt["t_defender_base_s"] + 0.5
