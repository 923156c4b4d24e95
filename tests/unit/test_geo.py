"""perimeter_mav.geo: WGS84 <-> ECEF <-> NED/ENU, round trips to well below a millimetre."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perimeter_mav import geo

lat_s = st.floats(-89.0, 89.0)
lon_s = st.floats(-180.0, 180.0)
alt_s = st.floats(-500.0, 9000.0)
off_s = st.floats(-10_000.0, 10_000.0)


def test_known_ecef_points():
    assert geo.geodetic_to_ecef(0.0, 0.0, 0.0) == pytest.approx([geo.WGS84_A_M, 0.0, 0.0], abs=1e-6)
    assert geo.geodetic_to_ecef(90.0, 0.0, 0.0) == pytest.approx([0.0, 0.0, geo.WGS84_B_M], abs=1e-6)
    assert geo.geodetic_to_ecef(0.0, 90.0, 100.0) == pytest.approx(
        [0.0, geo.WGS84_A_M + 100.0, 0.0], abs=1e-6
    )
    lat, _lon, alt = geo.ecef_to_geodetic([0.0, 0.0, -geo.WGS84_B_M - 10.0])
    assert lat == -90.0 and alt == pytest.approx(10.0, abs=1e-6)


def test_ned_axes_point_north_east_down():
    o = geo.GeoOrigin(-35.363261, 149.165230, 584.0)
    north = o.to_ned(-35.363261 + 0.001, 149.165230, 584.0)
    assert north[0] == pytest.approx(110.9, abs=0.5) and abs(north[1]) < 1e-6 and north[2] > 0  # curvature
    east = o.to_ned(-35.363261, 149.165230 + 0.001, 584.0)
    assert east[1] == pytest.approx(90.8, abs=0.5) and abs(east[0]) < 0.01
    up = o.to_ned(-35.363261, 149.165230, 594.0)
    assert up == pytest.approx([0.0, 0.0, -10.0], abs=1e-6)
    assert o.to_enu(-35.363261, 149.165230, 594.0) == pytest.approx([0.0, 0.0, 10.0], abs=1e-6)


@settings(max_examples=300, deadline=None)
@given(lat_s, lon_s, alt_s)
def test_ecef_round_trip(lat, lon, alt):
    lat2, lon2, alt2 = geo.ecef_to_geodetic(geo.geodetic_to_ecef(lat, lon, alt))
    assert abs(lat2 - lat) < 1e-9 and abs(alt2 - alt) < 1e-4
    assert abs(math.remainder(lon2 - lon, 360.0)) < 1e-9


@settings(max_examples=300, deadline=None)
@given(lat_s, lon_s, alt_s, off_s, off_s, st.floats(-2000.0, 2000.0))
def test_ned_round_trip_mm_over_10km(lat0, lon0, alt0, n, e, d):
    o = geo.GeoOrigin(lat0, lon0, alt0)
    lat, lon, alt = o.from_ned([n, e, d])
    back = o.to_ned(lat, lon, alt)
    assert np.max(np.abs(back - [n, e, d])) < 1e-3
    back_enu = geo.geodetic_to_enu(lat, lon, alt, lat0, lon0, alt0)
    assert np.max(np.abs(back_enu - [e, n, -d])) < 1e-3
    assert geo.enu_to_geodetic([e, n, -d], lat0, lon0, alt0) == pytest.approx((lat, lon, alt), abs=1e-9)
    assert geo.ned_to_geodetic([n, e, d], lat0, lon0, alt0) == pytest.approx((lat, lon, alt), abs=1e-9)


def test_two_origins_agree_through_geodetic():
    a = geo.GeoOrigin(47.397742, 8.545594, 488.0)
    b_lat, b_lon, b_alt = a.from_ned([300.0, -1200.0, 5.0])
    b = geo.GeoOrigin(b_lat, b_lon, b_alt)
    p_lat, p_lon, p_alt = b.from_ned([10.0, 20.0, -3.0])
    p_in_a = a.to_ned(p_lat, p_lon, p_alt)
    assert p_in_a == pytest.approx([310.0, -1180.0, 2.0], abs=0.05)  # tangent planes differ slightly


def test_frame_swaps_vectorised():
    v = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    assert geo.ned_to_enu(v).tolist() == [[2.0, 1.0, -3.0], [5.0, 4.0, -6.0]]
    assert geo.enu_to_ned(geo.ned_to_enu(v)).tolist() == v.tolist()


@pytest.mark.parametrize("bad", [(91.0, 0.0), (math.nan, 0.0), (0.0, math.inf)])
def test_invalid_inputs_raise_typed_error(bad):
    with pytest.raises(geo.GeoError):
        geo.GeoOrigin(bad[0], bad[1], 0.0)
    with pytest.raises(geo.GeoError):
        geo.ecef_to_geodetic([math.nan, 0.0, 0.0])
