"""The --wind string form and WindConfig validation."""

import math

import pytest

from sim.wind import WindConfig, WindError, parse_wind, turbulence_preset


def test_full_example():
    w = parse_wind("steady=3,0,0;gust=2@10s/3s;turb=light;seed=7")
    assert w.steady_ned_mps == (3.0, 0.0, 0.0)
    assert w.gust_amplitude_ned_mps == (2.0, 0.0, 0.0)  # scalar gust along the steady wind
    assert (w.gust_start_s, w.gust_duration_s) == (10.0, 3.0)
    sig, length = turbulence_preset("light")
    assert w.turbulence_sigma_uvw_mps == pytest.approx(sig)
    assert w.turbulence_length_uvw_m == pytest.approx(length)
    assert w.seed == 7
    assert w.turb_speed_mps == pytest.approx(5.0)  # max(|steady|, 5 m/s)


def test_forms():
    assert parse_wind(None) is None and parse_wind("") is None and parse_wind("none") is None
    w = parse_wind("gust=0,1.5,-0.5@2/4s; turb=0.8/30 ; turbspeed=8")
    assert w.gust_amplitude_ned_mps == (0.0, 1.5, -0.5)
    assert w.turbulence_sigma_uvw_mps == (0.8, 0.8, 0.8)
    assert w.turbulence_length_uvw_m == (30.0, 30.0, 30.0)
    assert w.turb_speed_mps == 8.0
    w = parse_wind("steady=0,-4,0;gust=1@0s/1s")
    assert w.gust_amplitude_ned_mps == pytest.approx((0.0, -1.0, 0.0))
    assert parse_wind("turb=1,1,0.5/100,100,20").turbulence_length_uvw_m == (100.0, 100.0, 20.0)


def test_presets_follow_mil_f_8785c():
    (su, sv, sw), (lu, lv, lw) = turbulence_preset("moderate", altitude_m=10.0)
    h_ft = 10.0 / 0.3048
    assert sw == pytest.approx(0.1 * 30 * 0.514444)
    assert su == pytest.approx(sw / (0.177 + 0.000823 * h_ft) ** 0.4)
    assert lw == pytest.approx(10.0)
    assert lu == pytest.approx(h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * 0.3048)
    assert su == sv and lu == lv


@pytest.mark.parametrize(
    ("spec", "named"),
    [
        ("steady=3,0", "steady=3,0"),
        ("steady=a,b,c", "steady=a,b,c"),
        ("gust=2@10s", "gust=2@10s"),
        ("gust=2", "gust=2"),
        ("turb=stormy", "turb=stormy"),
        ("wind=3", "unknown key"),
        ("seed=x", "seed=x"),
        ("seed=-1", "seed"),
        ("steady=1,0,0;steady=2,0,0", "given twice"),
        ("steady", "KEY=VALUE"),
        ("turb=-1", "sigma"),
        ("gust=1@0s/0s", "duration"),
        ("steady=nan,0,0", "steady"),
    ],
)
def test_errors_name_the_item_and_what_is_accepted(spec, named):
    with pytest.raises(WindError) as e:
        parse_wind(spec)
    msg = str(e.value)
    assert named in msg
    assert "accepted" in msg


def test_config_is_frozen_and_calm():
    w = WindConfig()
    assert w.is_calm
    with pytest.raises(AttributeError):
        w.seed = 3  # type: ignore[misc]
    assert not WindConfig(steady_ned_mps=(1.0, 0.0, 0.0)).is_calm


def test_gust_shape_is_one_minus_cosine():
    w = parse_wind("gust=2,0,0@10s/4s")
    assert w.gust_ned_mps(9.99) == (0.0, 0.0, 0.0)
    assert w.gust_ned_mps(12.0)[0] == pytest.approx(2.0)
    assert w.gust_ned_mps(11.0)[0] == pytest.approx(1.0)
    assert w.gust_ned_mps(14.01) == (0.0, 0.0, 0.0)
    assert math.isclose(w.gust_ned_mps(10.0)[0], 0.0, abs_tol=1e-12)


def test_default_seed_from_the_cli_seed():
    assert parse_wind("turb=light", default_seed=42).seed == 42
    assert parse_wind("turb=light;seed=3", default_seed=42).seed == 3
