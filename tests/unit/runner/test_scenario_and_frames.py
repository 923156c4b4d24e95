"""Scenario validation, endpoint parsing and the NED <-> game frame maps (pure, no sockets)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.link import EndpointError, GameFrameMap, parse_endpoint
from perimeter_mav.scenario import ScenarioError, from_mapping, load_scenario

REPO = Path(__file__).resolve().parents[3]


def test_demo_scenario_is_the_papers_configuration():
    s = load_scenario(REPO / "mission" / "demo.toml")
    assert s.R_m == 10.0
    assert (s.psi0_rad, s.phi0_rad, s.r0_m) == (0.9, pytest.approx(0.3 * math.pi), 2 * s.R_m)
    assert s.nu == 1.0


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"game": {"R_m": -1.0}}, "R_m"),
        ({"game": {"r0_m": 5.0}}, "game.r0_m"),
        ({"game": {"nu": 1.5}}, "game.nu"),
        ({"game": {"z0": [0.1, 0.2]}}, "game.z0"),
        ({"game": {"warp": 9}}, "game.warp"),
        ({"defender": {"strategy": "kamikaze"}}, "defender.strategy"),
        ({"control": {"mode": "teleport"}}, "control.mode"),
        ({"site": {"fence_radius_m": math.nan}}, "site.fence_radius_m"),
        ({"site": {"fence_altitude_m": math.nan}}, "site.fence_altitude_m"),
        ({"site": {"fence_radius_m": "far"}}, "site.fence_radius_m"),
        ({"site": {"fence_radius_m": math.inf}}, "site.fence_radius_m"),
        ({"game": {"R_m": "ten"}}, "game.R_m"),
        ({"game": {"R_m": "ten", "r0_over_R": 2.0}}, "game.R_m"),
        ({"game": {"z0": ["a", 0.2, 20.0]}}, "game.psi0_rad"),
        ({"game": {"nu": math.nan}}, "game.nu"),
        ({"game": {"max_game_time_s": True}}, "game.max_game_time_s"),
        ({"control": {"rate_hz": [20]}}, "control.rate_hz"),
        ({"control": {"limit_speed": "yes"}}, "control.limit_speed"),
        ({"control": {"gcs_failsafe": "eject"}}, "control.gcs_failsafe"),
        ({"control": {"ready_timeout_s": -1}}, "control.ready_timeout_s"),
        ({"site": {"center": [1.0, "x", 3.0]}}, "site.center"),
        ({"site": {"center": 5}}, "site.center"),
        ({"name": 3}, "name"),
        ({"intruder": {"vehicle": ["rover"]}}, "intruder.vehicle"),
        ({"site": {"center": [100.0, 0.0, 0.0]}}, "site.center"),
        ({"weather": {}}, "[weather]"),
        ({"game": {"r0_over_R": 0.5}}, "r0_over_R"),
        ({"defender": {"model_lag_s": -0.1}}, "defender.model_lag_s"),
        ({"defender": {"model_lag_s": math.nan}}, "defender.model_lag_s"),
        ({"defender": {"model_delay_s": "slow"}}, "defender.model_delay_s"),
        ({"defender": {"model_delay_s": 9.0}}, "defender.model_delay_s"),
        ({"defender": {"model_accel_max_mps2": 0.0}}, "defender.model_accel_max_mps2"),
        ({"defender": {"model_accel_max_mps2": math.inf}}, "defender.model_accel_max_mps2"),
        ({"defender": {"model_jerk_max_mps3": True}}, "defender.model_jerk_max_mps3"),
    ],
)
def test_bad_scenarios_name_the_key(data, needle):
    with pytest.raises(ScenarioError) as info:
        from_mapping(data)
    assert needle in str(info.value)


_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.floats(allow_nan=True), max_size=4),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


@settings(max_examples=300, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(["game", "defender", "intruder", "control", "site"]),
        st.dictionaries(
            st.sampled_from(
                [
                    "R_m",
                    "z0",
                    "r0_over_R",
                    "nu",
                    "speed_mps",
                    "segment_m",
                    "strategy",
                    "rate_hz",
                    "mode",
                    "fence_radius_m",
                    "fence_altitude_m",
                    "center",
                    "vehicle",
                    "limit_speed",
                    "gcs_failsafe",
                    "takeoff_altitude_m",
                    "max_game_time_s",
                    "capture_radius_m",
                    "ready_timeout_s",
                    "model_lag_s",
                    "model_delay_s",
                    "model_accel_max_mps2",
                    "model_jerk_max_mps3",
                ]
            ),
            _VALUES,
            max_size=4,
        ),
        max_size=3,
    )
)
def test_any_toml_shaped_input_is_a_scenario_or_one_clear_error(data):
    """Whatever the values, from_mapping returns a usable scenario or raises ScenarioError, nothing else."""
    try:
        s = from_mapping(data)
    except ScenarioError as exc:
        assert "accepted" in str(exc) or "unknown" in str(exc)
        return
    assert math.isfinite(s.fence_radius) and s.fence_radius > s.r0_m > s.R_m > 0
    assert math.isfinite(s.fence_altitude) and s.fence_altitude > s.R_m
    assert s.defender_model.horizon_s >= 0.0  # a valid closed-loop model whatever was given


def test_defender_model_keys_reach_the_strategy_params():
    s = from_mapping(
        {
            "defender": {
                "strategy": "predictive",
                "model_lag_s": 0.11,
                "model_delay_s": 0.05,
                "model_accel_max_mps2": 2.5,
            }
        }
    )
    m = s.defender_model
    assert (m.lag_s, m.delay_s, m.accel_max_mps2, m.jerk_max_mps3) == (0.11, 0.05, 2.5, None)
    assert s.to_json()["model_jerk_max_mps3"] is None
    back = s.with_defender_model(m.__class__(lag_s=0.2))
    assert back.defender_model.lag_s == 0.2 and back.model_accel_max_mps2 is None


def test_unreadable_scenario_files_are_one_clear_error(tmp_path):
    with pytest.raises(ScenarioError, match="is a directory"):
        load_scenario(tmp_path)
    latin = tmp_path / "latin.toml"
    latin.write_bytes('name = "d\xe9fense"\n'.encode("latin-1"))
    with pytest.raises(ScenarioError, match="not UTF-8"):
        load_scenario(latin)


def test_r0_over_R_and_missing_file(tmp_path):
    assert from_mapping({"game": {"R_m": 3.0, "r0_over_R": 2.0}}).r0_m == 6.0
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[game\nR_m = 3")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)


@pytest.mark.parametrize(
    ("url", "kind", "host", "port"),
    [
        ("udpin:0.0.0.0:14550", "udpin", "0.0.0.0", 14550),
        ("udp:127.0.0.1:14540", "udpin", "127.0.0.1", 14540),
        ("udpout:127.0.0.1:14560", "udpout", "127.0.0.1", 14560),
        ("tcp:localhost:5760", "tcp", "localhost", 5760),
    ],
)
def test_endpoint_forms(url, kind, host, port):
    ep = parse_endpoint(url)
    assert (ep.kind, ep.host, ep.port) == (kind, host, port)


def test_serial_endpoint_and_errors():
    ep = parse_endpoint("/dev/ttyACM0:921600")
    assert (ep.kind, ep.device, ep.baud) == ("serial", "/dev/ttyACM0", 921600)
    assert parse_endpoint("serial:/dev/ttyUSB0").baud == 57600
    for bad in ("udpin:14550", "ftp:1.2.3.4:21", "udpout:127.0.0.1:70000", "tcp:host:x", "nonsense"):
        with pytest.raises(EndpointError, match="accepted"):
            parse_endpoint(bad)


def test_frame_map_is_exact_against_geodetic_round_trips():
    center = GeoOrigin(-35.363261, 149.165230, 584.0)
    # a vehicle whose origin is 40 m east, 25 m north and 2 m above the centre
    lat, lon, alt = center.from_enu(np.array([40.0, 25.0, 2.0]))
    vehicle = GeoOrigin(lat, lon, alt)
    fmap = GameFrameMap(center, vehicle)
    np.testing.assert_allclose(fmap.b, [40.0, 25.0, 2.0], atol=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(20):
        ned = rng.uniform(-300, 300, 3)
        via_geo = center.to_enu(*vehicle.from_ned(ned))
        np.testing.assert_allclose(fmap.ned_to_game(ned), via_geo, atol=1e-6)
        np.testing.assert_allclose(fmap.game_to_ned(fmap.ned_to_game(ned)), ned, atol=1e-9)
        vel = rng.uniform(-5, 5, 3)
        np.testing.assert_allclose(fmap.game_vel_to_ned(fmap.ned_vel_to_game(vel)), vel, atol=1e-12)
    # NED north is game +y, NED down is game -z (near the origin the rotation is the axis swap)
    np.testing.assert_allclose(fmap.ned_vel_to_game(np.array([1.0, 0.0, 0.0])), [0, 1, 0], atol=1e-5)
    np.testing.assert_allclose(fmap.ned_vel_to_game(np.array([0.0, 0.0, 1.0])), [0, 0, -1], atol=1e-5)
