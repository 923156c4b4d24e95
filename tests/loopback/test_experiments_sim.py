"""The experiments on the full stack: a reduced sweep of each on two lockstep perimeter-sim processes.

Tolerances against the first-order game of the same (varied) scenario, from the dynamics:

- scale, l_d: the game starts from hover, so the quadrotor loses about v^2 / (2 a) + the jerk ramp
  (0.13 + ~0.2 m at 0.8 m/s, 2.5 m/s^2, 10 m/s^3) and the rover v^2 / (2 a) = 0.32 m at 1 m/s^2 before
  either moves at speed, and the start point is only held to 0.3 m: |l_d - l_d^fo| <= 1.0 m of arc
  (measured: 0.45-0.51 m at R = 3 m). The intruder must still win (its first-order margin is 0.27 R).
- compare, l_s: the same start lags, plus the defender's approach to the base (a velocity-mode descent
  that settles to the base tolerance 0.25 m): |l_s - l_s^fo| <= 1.5 m at R = 10 m (l_s / R within 0.15).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mission.experiments import compare, experiment_main
from mission.experiments.cli import run_specs, write_outputs
from mission.experiments.store import ResultStore

pytestmark = [pytest.mark.loopback, pytest.mark.slow]


def test_scale_sim_one_radius(tmp_path: Path) -> None:
    out = tmp_path / "scale"
    rc = experiment_main("scale", model="sim", trials=1, radii=[3.0], workers=1, out_dir=str(out), rrd=False)
    assert rc == 0
    rows = json.loads((out / "results.json").read_text())
    assert len(rows) == 1
    r = rows[0]
    assert r["status"] == "ok" and r["winner"] == "intruder" and r["terminal_event"] == "breach"
    assert abs(r["l_d_over_R"] - r["fo_l_d_over_R"]) * r["R_m"] <= 1.0
    assert r["seed"] == 300000 and "var_thrust_factor" in r and r["sim_ticks"] > 50
    for name in ("results.csv", "summary.csv", "report.md", "ld_over_R_vs_R.png", "xyz_vs_t.png"):
        assert (out / name).exists(), name
    assert (out / "traj" / "scale_sim_R3_trial0.npz").exists()


@pytest.mark.extended  # the predictive C4 test below runs the sim comparison too
def test_compare_sim_one_configuration(tmp_path: Path) -> None:
    out = tmp_path / "compare"
    store = ResultStore(out, "compare", "sim")
    specs = compare.specs("sim", 1, configs=["C3"], readings=["defender_base"])
    ok, failed, interrupted = run_specs(specs, store, workers=2, desc="compare (sim, C3)")
    assert (ok, failed, interrupted) == (2, 0, False)
    write_outputs("compare", "sim", store, 0.0)
    rows = store.rows()
    for r in rows:
        assert r["winner"] == "defender" and r["l_s_over_R"] is not None
        # l_s is the distance between the agents when the defender reaches the base: a lag of dt in the
        # defender's arrival moves the (slower, 0.6 m/s) intruder by up to 0.6 dt. Both strategies' arrivals
        # are within ~1 s of first order in the sim (start-up of the quad's velocity loop), so within
        # 0.6 m / R + the intruder's own start-up: 0.15 at R = 10.
        assert abs(r["l_s_over_R"] - r["fo_l_s_over_R"]) <= 0.15, (
            r["strategy"],
            r["l_s_over_R"],
            r["fo_l_s_over_R"],
        )
    assert (out / "ls_over_R_bars.png").exists() and (out / "summary.csv").exists()


def test_predictive_defender_ends_the_swing_near_the_base(tmp_path: Path) -> None:
    """C4, full stack, nominal: the optimal defender swings about the intruder's azimuth near the base
    (reaching it ~2.9 s after first order, docs/experiments.md); the predictive one, planning on the
    identified closed loop, reaches it within 0.5 s of first order and with the larger l_s."""
    store = ResultStore(tmp_path / "c4", "compare", "sim")
    specs = compare.specs(
        "sim", 1, configs=["C4"], readings=["defender_base"], strategies=["optimal", "predictive"]
    )
    assert run_specs(specs, store, workers=2, desc="compare (sim, C4)") == (2, 0, False)
    by = {r["strategy"]: r for r in store.rows()}
    opt, pred = by["optimal"], by["predictive"]
    assert pred["scn_model_lag_s"] > 0.05 and pred["scn_model_delay_s"] > 0.0  # the sim's identified model
    assert pred["fo_t_defender_base_s"] == opt["fo_t_defender_base_s"]  # same first-order reference
    assert pred["t_defender_base_s"] - pred["fo_t_defender_base_s"] < 0.5
    assert opt["t_defender_base_s"] - opt["fo_t_defender_base_s"] > 1.5
    assert pred["l_s_over_R"] > opt["l_s_over_R"] + 0.05
