"""Airframe TOML loading and validation, and the parameter interface of make_vehicle."""

import math
from pathlib import Path

import pytest

from sim.dynamics.airframe import (
    AIRFRAME_DIR,
    GRAVITY_MPS2,
    AirframeError,
    load_quad_airframe,
    load_rover_airframe,
)
from sim.models import make_vehicle


def test_paper_airframe_matches_the_paper_and_the_box_arm_model():
    af = load_quad_airframe("quad_paper")
    assert af.mass_kg == 1.8
    assert (af.size_x_m, af.size_y_m, af.size_z_m) == (0.735, 0.735, 0.200)
    assert 1.9 <= af.thrust_to_weight <= 2.1
    # recompute the inertia from the box + arms + point-motor model documented in the TOML
    d = (af.size_x_m - af.prop_diameter_m) / 2
    arm = d * math.sqrt(2)
    assert arm == pytest.approx(af.arm_length_m, abs=1e-3)
    m_hub, m_motor, m_arm = 1.2, 0.10, 0.05
    assert m_hub + 4 * (m_motor + m_arm) == pytest.approx(af.mass_kg)
    ixx = m_hub / 12 * (0.18**2 + 0.12**2) + 4 * m_motor * d**2 + 4 * m_arm * arm**2 / 6
    izz = m_hub / 12 * (2 * 0.18**2) + 8 * m_motor * d**2 + 4 * m_arm * arm**2 / 3
    assert af.inertia_xx_kgm2 == pytest.approx(ixx, rel=1e-3)
    assert af.inertia_yy_kgm2 == pytest.approx(ixx, rel=1e-3)
    assert af.inertia_zz_kgm2 == pytest.approx(izz, rel=1e-3)
    hover = af.hover_rotor_speed_radps
    assert 4 * af.thrust_coeff_n_per_radps2 * hover**2 == pytest.approx(af.mass_kg * GRAVITY_MPS2)


def _write_variant(tmp_path: Path, old: str, new: str) -> Path:
    text = (AIRFRAME_DIR / "quad_paper.toml").read_text()
    assert old in text
    p = tmp_path / "variant.toml"
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize(
    ("old", "new", "needles"),
    [
        ("mass_kg = 1.8", "mass_kg = -1.0", ["mass_kg", "-1.0", "range"]),
        (
            "motor_time_constant_s = 0.035",
            "motor_time_constant_s = 5.0",
            ["motor_time_constant_s", "5.0", "[0.002, 1.0]"],
        ),
        ("mass_kg = 1.8", 'mass_kg = "heavy"', ["mass_kg", "heavy", "not a number"]),
        ("mass_kg = 1.8", "mass_kgs = 1.8", ["mass_kgs", "unknown"]),
        ("drag_z_ns_per_m = 0.40", "", ["drag_z_ns_per_m", "missing"]),
        (
            "rotor_speed_min_radps = 100.0",
            "rotor_speed_min_radps = 2000.0",
            ["rotor_speed_min_radps", "2000.0"],
        ),
        (
            "thrust_coeff_n_per_radps2 = 8.83e-6",
            "thrust_coeff_n_per_radps2 = 4.0e-6",
            ["thrust_coeff_n_per_radps2"],
        ),
    ],
)
def test_validation_errors_name_the_key_and_value(tmp_path, old, new, needles):
    path = _write_variant(tmp_path, old, new)
    with pytest.raises(AirframeError) as err:
        load_quad_airframe(str(path))
    for needle in needles:
        assert needle in str(err.value)
    assert isinstance(err.value, ValueError)


def test_overrides_are_validated_by_name():
    assert load_quad_airframe(overrides={"drag_xy_ns_per_m": 0.0}).drag_xy_ns_per_m == 0.0
    with pytest.raises(AirframeError, match="drag_xy_ns_per_m"):
        load_quad_airframe(overrides={"drag_xy_ns_per_m": -3.0})
    with pytest.raises(AirframeError, match="no such file"):
        load_quad_airframe("no_such_airframe")
    assert load_rover_airframe().max_speed_mps == 2.0


def test_make_vehicle_params_and_set_param():
    q = make_vehicle("quad", params={"max_speed_xy_mps": 3.0, "control_hz": 1000.0})
    assert q.get_params() == {
        "max_speed_xy_mps": 3.0,
        "max_speed_up_mps": 2.5,
        "max_speed_down_mps": 1.5,
        "max_accel_xy_mps2": 2.5,
        "max_accel_z_mps2": 2.5,
        "max_yaw_rate_radps": 1.5,
    }
    assert q.ctrl_every == 1
    q.set_param("max_accel_xy_mps2", 4.0)
    assert q.get_params()["max_accel_xy_mps2"] == 4.0
    with pytest.raises(KeyError, match="max_speed_xy_mps"):
        q.set_param("WPNAV_SPEED", 5.0)
    with pytest.raises(ValueError, match="max_speed_up_mps"):
        q.set_param("max_speed_up_mps", -1.0)
    with pytest.raises(KeyError, match="accepted"):
        make_vehicle("quad", params={"no_such_key": 1.0})
    r = make_vehicle("rover")
    assert r.get_params() == {"max_speed_mps": 2.0, "max_accel_mps2": 1.0, "max_yaw_rate_radps": 1.5}
    with pytest.raises(KeyError, match="max_speed_mps"):
        r.set_param("max_speed_xy_mps", 1.0)
    with pytest.raises(ValueError, match="kind"):
        make_vehicle("boat")
    with pytest.raises(ValueError, match="physics_hz"):
        make_vehicle("quad", physics_hz=200.0)
